"""Files: atomic writes, JSON, provenance, rerun recordings and reading them back."""
