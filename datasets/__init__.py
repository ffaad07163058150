"""Dataset and result files: every reader beside its writer; units converted here.

On disk the units are BOP's (millimetres); in memory they are metres. The conversion
happens in this package only.
"""
