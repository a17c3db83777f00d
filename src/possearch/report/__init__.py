"""Reports of experiments: tables and report.md (tables), figures (plotting, optional)."""
