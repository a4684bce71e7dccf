"""Point-set analysis shared by the builder and the studies: spectra, metrics, Lloyd, targets."""
