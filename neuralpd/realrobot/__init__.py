"""A real robot's logs, what they say about its plant and controllers, and how well a simulation predicts
them; a chain, lowest first (tests/test_layers.py holds it): the robot a log was made on and the fits'
maths (logged_robot, actuators, controller_fits, figures); reading logs (bags, logs); the logged runs and
the Plant value with its file (runs, plant, actuator_intervals, fit_choice); replay, then the closed-loop
fit (closed_loop), then identification (identify) and its leave-one-run-out misses (misses); the files
identify writes (identification_report); the commands (commands) and the whole study (sim2real)."""
