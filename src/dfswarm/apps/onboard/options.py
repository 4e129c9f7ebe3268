"""The options every onboard command shares: the DDS domain, the topic names, the DDS
configuration, and the transport's test hook."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import click

from ..common import BadInput
from . import wire


def _default_domain() -> int:
    v = os.environ.get("ROS_DOMAIN_ID", "0")
    return int(v) if v.isdigit() and int(v) <= 232 else 0


def dds_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """--domain, --namespace, --cmd-vel, --odom, --dds-config, --added-delay, --quiet."""
    opts = [
        click.option(
            "--domain",
            type=click.IntRange(0, 232),
            default=_default_domain,
            help="DDS domain id (default: $ROS_DOMAIN_ID, else 0).",
        ),
        click.option(
            "--namespace",
            default="swarm",
            show_default=True,
            help="ROS 2 namespace of the topics (/NAMESPACE/agent_K/cmd_vel).",
        ),
        click.option(
            "--cmd-vel",
            "cmd_vel",
            default="agent_{k}/cmd_vel",
            show_default=True,
            help="cmd_vel topic pattern ({k}: the agent; a leading / is absolute).",
        ),
        click.option(
            "--odom",
            default="agent_{k}/odom",
            show_default=True,
            help="odom topic pattern ({k}: the agent; a leading / is absolute).",
        ),
        click.option(
            "--dds-config",
            type=click.Path(exists=True, dir_okay=False),
            default=None,
            help="A Cyclone DDS XML configuration (default: this machine only - "
            "loopback, no multicast, peers on 127.0.0.1).",
        ),
        click.option(
            "--added-delay",
            type=click.FloatRange(min=0.0),
            default=0.0,
            hidden=True,
            help="Test hook: hold every received message this long [s].",
        ),
        click.option("--quiet", "-q", is_flag=True, help="No progress lines."),
    ]
    for opt in reversed(opts):
        func = opt(func)
    return func


def topics_from(dds: dict[str, Any]) -> wire.Topics:
    try:
        return wire.Topics(dds["namespace"], dds["cmd_vel"], dds["odom"])
    except ValueError as exc:
        raise BadInput(
            f"--{str(exc).split(':')[0].replace('_', '-')}: {str(exc).split(':', 1)[1].strip()}"
        ) from None


def open_from(dds: dict[str, Any]) -> Any:
    from .transport import open_transport

    try:
        return open_transport(dds["domain"], dds["dds_config"], dds["added_delay"])
    except ImportError as exc:
        raise BadInput(str(exc)) from None


def forward(dds: dict[str, Any]) -> list[str]:
    """The same options as command-line arguments (for the processes ``fly`` starts)."""
    args = [
        "--domain",
        str(dds["domain"]),
        "--namespace",
        dds["namespace"],
        "--cmd-vel",
        dds["cmd_vel"],
        "--odom",
        dds["odom"],
    ]
    if dds["dds_config"]:
        args += ["--dds-config", str(dds["dds_config"])]
    if dds["added_delay"]:
        args += ["--added-delay", repr(float(dds["added_delay"]))]
    if dds["quiet"]:
        args.append("--quiet")
    return args
