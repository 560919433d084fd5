"""Experiments, benchmarks and the paper's figures and tables: each module is one ``jaxplan`` subcommand.

No algorithms live here (DESIGN.md section 4, layer 10): modules parse options, call the library
once, and write results with their provenance (``jaxplan.provenance``).
"""
