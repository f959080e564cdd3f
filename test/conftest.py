"""Test configuration: the DDS harness (isolated domain, node subprocesses, matching waits)."""

pytest_plugins = ["contact_common.testing", "pytester"]
