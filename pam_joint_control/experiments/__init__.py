"""The paper's experiments (make reproduce) and the report they write."""
