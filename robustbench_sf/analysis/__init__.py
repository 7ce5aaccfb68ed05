"""Numbers from records: statistics, sequential tests, tables, pages, plots, the reference."""
