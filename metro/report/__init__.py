"""The certification report: results.json -> one self-contained HTML file."""
