__version__ = "0.2.0"
#: the env's name and version (PettingZoo's metadata name; models record it and are refused by another)
ENV_NAME = "fleet_v4"
