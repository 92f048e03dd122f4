"""Generated code, the only generated code in armctl: one module per arm model.

Written by ``python -m armctl.derive`` from the descriptions in
:mod:`armctl.arms` (see :mod:`armctl.derive`); do not edit by hand.
``tests/test_description.py`` regenerates every module and fails on a difference.
"""
