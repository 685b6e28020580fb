"""Suite-wide set-up that must run before any test module is imported.

pymavlink's ``mavutil`` picks its wire protocol once, when first imported: MAVLink 2
only if ``MAVLINK20`` is set then. Our vehicles and ground speak MAVLink 2 (messages
such as CAMERA_IMAGE_CAPTURED, id 263, do not exist in MAVLink 1), so every test
that reads frames with ``mavutil`` needs it, whichever test module imports it first.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
