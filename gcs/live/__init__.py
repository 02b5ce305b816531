"""The live flight: the mission lifecycle over MAVLink, the formation tick, the live view, the demo."""
