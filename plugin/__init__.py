"""trihex: tile-based sampling with user-specified Fourier spectra (Wachtel et al. 2014)."""
__version__ = "0.1.0"
