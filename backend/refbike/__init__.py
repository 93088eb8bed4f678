"""RefBike: model matching for a steer-by-wire bicycle.

Sub-packages (arrows point one way): ``service -> diagnosis -> trials -> dynamics``,
``service -> store``, ``device_bridge -> dynamics``. ``dynamics`` imports nothing of ours.
"""

__version__ = "0.1.0"
