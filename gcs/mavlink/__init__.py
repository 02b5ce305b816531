"""The MAVLink guidance bridge: links, telemetry, command tracking and one adapter per autopilot flavour.

``gcs.mission`` drives these from one asyncio loop; nothing here starts threads or keeps global state.
"""
