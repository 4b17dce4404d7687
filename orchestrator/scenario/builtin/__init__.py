"""The built-in scenarios: one TOML file each, data only (read by :mod:`auvsync_orchestrator.scenario.load`).

May import: nothing (it holds no code; a package so that the files are packaged as its data).
"""
