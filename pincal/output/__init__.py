"""The calibrated robot out: result folders, the exact URDF export and its sidecar, compensation.

The fourth stage of pincal's flow: it reads identification results and never imports the view
or the command line.
"""
