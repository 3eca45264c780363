"""The view: the Meshcat scene of nominal against calibrated, its page and server, the plots.

The fifth stage of pincal's flow: it reads calibration results; only the command line imports it.
"""
