"""The ``spherebench`` commands, one module each (its name is the command's): every module has
``add_parsers(sub)``, which adds its command(s) to the top-level subparsers and points each at
its ``cmd_*`` function. ``spherebench.cli`` imports a module only when its command runs."""
