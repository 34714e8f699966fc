"""Validation drivers: scripts that regenerate the paper's figures and checks (``python -m validation.NAME``)."""
