"""Merit: the GP-UCB mode search of Kroemer & Peters (2011) as a parameter-tuning service."""

__version__ = "0.1.0"
