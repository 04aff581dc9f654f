#!/usr/bin/env python3
"""Start a conn_maint mission: world, relay, monitor and N robot nodes as separate processes.

    python launch_scripts/supervisor.py --scenario config/default.yaml --out run.mcap

Same arguments as ``conn-maint run`` (this calls the same importable module).
"""

import sys

from conn_maint.cli.run import standalone_main as main

if __name__ == "__main__":
    sys.exit(main())
