"""MAVLink: pymavlink as the codec over asyncio UDP, one link per vehicle, routed by sysid.

- ``codec``: encode and decode frames (each datagram on its own);
- ``transport``: ``udpin:``/``udpout:`` sockets, and other pymavlink connection strings
  (serial radios) on a reader thread;
- ``connection``: one transport shared by one or more vehicles, routed by sysid;
- ``vehicle``: one vehicle's link: GCS heartbeat, typed telemetry, the command protocol
  (``commands``), the camera's detections with gap recovery (``camera``), its tlog;
- ``adapters``: PX4 offboard, ArduPilot guided and MAVSDK behind one interface.
"""
