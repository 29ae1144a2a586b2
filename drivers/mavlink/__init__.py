"""MAVLink 2 (ardupilotmega dialect) ground-station driver on pymavlink."""
