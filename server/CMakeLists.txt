# mugshotd - placeholder
