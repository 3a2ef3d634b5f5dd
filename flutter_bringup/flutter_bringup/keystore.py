"""``make_keystore DIR``: provision the keys of a secured graph (docs/security.md).

The runner makes fresh keys for each run by itself; a keystore folder is for keys that must
outlive a run: nodes started by hand (``-p keystore:=DIR``), ``run_scenario --keystore DIR``,
an operator's tool. One random key per identity, the folder 0700 and the keys 0600, as the
nodes and the runner require.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flutter_node_common.authentication import (
    IDENTITIES,
    KeystoreError,
    key_path,
    load_keys,
    write_keystore,
)

__all__ = ['EXIT_REFUSED', 'main']

#: Exit status when keys exist already (without ``--force``) or the folder cannot be made safe.
EXIT_REFUSED = 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='make_keystore',
        description='Write a keystore folder: one owner-only key per identity '
        f'({", ".join(IDENTITIES)}) for secured runs and nodes started by hand.',
    )
    parser.add_argument('directory', type=Path, help='keystore folder (created 0700)')
    parser.add_argument(
        '--force', action='store_true', help='replace existing keys (old ones stop verifying)'
    )
    args = parser.parse_args(argv)
    existing = [p.name for p in (key_path(args.directory, i) for i in IDENTITIES) if p.exists()]
    # A silent overwrite would split a graph whose nodes still hold the old keys.
    if existing and not args.force:
        print(
            f'make_keystore: {args.directory} already has {", ".join(existing)} '
            '(--force replaces them)',
            file=sys.stderr,
        )
        return EXIT_REFUSED
    try:
        write_keystore(args.directory)
        load_keys(args.directory, IDENTITIES)  # what every node will check
    except (KeystoreError, OSError) as error:
        print(f'make_keystore: {error}', file=sys.stderr)
        return EXIT_REFUSED
    print(f'{args.directory}: keys for {", ".join(IDENTITIES)} (owner-only)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
