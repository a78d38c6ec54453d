"""One module per `dtdata` command; `dtdata.cli` loads them lazily."""
