"""Studies: renders, figures, benchmarks and one module per study."""
