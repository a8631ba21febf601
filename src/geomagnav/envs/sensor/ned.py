"""``ned``: the paper's literal reading, the field's north, east and down components X, Y, Z.

The vehicle reads the field resolved in NED whatever way it points, as if it knew its heading exactly;
the noise and a bias are drawn per NED axis. The default sensor.
"""

from geomagnav.envs.sensor.base import MEASURE_NED, Sensor

NED = Sensor(name="ned", summary="the paper's literal NED reading X, Y, Z (default)", reading="ned",
             measure=MEASURE_NED)
