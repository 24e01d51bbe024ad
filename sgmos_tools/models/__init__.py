"""The SG-MOS network: SalsaNext modules, adjacent scan association, kNN post-processing, checkpoints.

Import the submodules directly (``from sgmos_tools.models.sgmos import SGMOS``); importing this package does not
load torch.
"""
