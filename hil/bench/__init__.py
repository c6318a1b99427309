"""The bench software: recording geo-referenced radar frames from the live links, imaging, reporting."""
