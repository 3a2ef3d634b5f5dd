"""Isolation of integration tests on loopback DDS.

Every test gets its own ``ROS_DOMAIN_ID`` and discovery limited to this host, so parallel or
consecutive runs never see each other's traffic. The ids are leased from the host-wide
allocator (:mod:`flutter_bringup.domains`: one flock per id), which the SITL runs of
``campaign run --sitl`` use too, so tests, campaign workers and other test sessions on the
machine never share a domain. A test's leases are released when it ends (``conftest.py``).
"""

from __future__ import annotations

from flutter_bringup.domains import DEFAULT_DOMAINS, DomainLease, acquire_domain, isolated_env

__all__ = ['isolated_env', 'next_domain_id', 'release_domains']

#: Wall time to wait for a free id when all are leased [s].
_LEASE_TIMEOUT_S = 60.0
_held: list[DomainLease] = []


def next_domain_id() -> int:
    """Lease a domain id that no other process on this host holds; kept until released."""
    lease = acquire_domain(DEFAULT_DOMAINS, timeout=_LEASE_TIMEOUT_S)
    _held.append(lease)
    return lease.domain_id


def release_domains() -> None:
    """Give back every id leased by :func:`next_domain_id` (the end of a test)."""
    while _held:
        _held.pop().release()
