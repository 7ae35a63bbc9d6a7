"""The ``snn-deploy`` command line (one module per subcommand under ``commands/``)."""
