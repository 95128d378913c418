"""Statistics, curves and reports over the platform's trial data."""
