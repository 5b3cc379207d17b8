"""The fleet link: one MAVLink 2 layer over pymavlink for the bundled SITL and real vehicles.

``transport`` moves bytes (UDP in/out, TCP, serial), ``connection`` frames them as MAVLink
with this station's identity, signing and tlog, ``registry`` knows which vehicle is where,
``telemetry`` keeps each vehicle's state, ``frames`` puts every vehicle into one shared ENU
frame, ``commands`` turns COMMAND_LONG/INT into awaitable requests, ``streamer`` sends
setpoints at a fixed rate and never repeats a stale one, and ``fleet`` ties them together on
one asyncio loop.
"""
