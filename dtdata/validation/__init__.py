"""Validation: tables in, a report of every failure (file, row, column, reason code) out.

- :mod:`dtdata.validation.schema`: ``schemas/*.json`` -> column records, the
  pyarrow schema, schema-conforming Arrow tables and the column reference
  in ``docs/tables.md``;
- :mod:`dtdata.validation.engine`: the checks of a dtdata recording, build or
  dataset (:func:`~dtdata.validation.engine.validate_path`);
- :mod:`dtdata.validation.drops`: the same checks on third-party drops in
  highD, inD and NGSIM layout.
"""
