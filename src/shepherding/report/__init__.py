"""Reports: tables and figures written from analysis results."""
