"""Reporting: the paper's published numbers (``paper_tables.yaml``) and their side-by-side rendering."""
