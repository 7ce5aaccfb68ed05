"""What is measured: the protocol definition, conditions, table layouts, budget profiles."""
