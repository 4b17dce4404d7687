"""The generated pages of the documentation site: the reference written from the code at build time.

* :mod:`.scenario_keys`: every key of a scenario file, from the pydantic models and their JSON Schema;
* :mod:`.cli_reference`: every command and option, from the argument parser (:func:`auvsync_orchestrator.cli._parser`);
* :mod:`.fmu_variables`: every variable of the three FMUs, from their one declaration per variable
  (:class:`auvsync_fmu_support.declare.Var`) and the slaves they register on;
* :mod:`.hook`: the MkDocs hook (``hooks:`` in mkdocs.yml) that puts them into the pages of
  ``docs/reference/`` in place of their markers, ``<!-- auvsync-reference: NAME -->``;
* :mod:`.cells`: the escaping of text into Markdown tables.

Each generator returns Markdown; nothing is written twice, so a new key, option or variable is
documented by its own declaration (tests/test_docs.py checks the pages cover them all).

May import: every package of the orchestrator (it documents them all, the CLI's parser included),
the FMU sources of ``src/``, and ``mkdocs`` in :mod:`.hook` only.
"""
