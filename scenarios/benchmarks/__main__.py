"""`python -m scenarios.benchmarks`: the benchmark runner (scenarios.benchmarks.run)."""

import sys

from scenarios.benchmarks.run import main

sys.exit(main())
