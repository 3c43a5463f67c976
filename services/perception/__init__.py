"""The perception service: core modules without Zenoh, bus wiring in service.py, commands in cli.py."""
