"""The report: tables and figures from a run's files. The only part of the product that imports matplotlib."""
