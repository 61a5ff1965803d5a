"""An example neuralpd plugin package: sliding-mode controllers and a Lissajous trajectory."""
