"""``python -m contact_common.testing``: remove Fast DDS shared-memory files no live process uses (``make test``
runs it after pytest)."""

from contact_common.testing import remove_stale_shm_files

for removed in remove_stale_shm_files():
    print(f"removed {removed}")
