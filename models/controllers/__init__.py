"""Controller blocks, one module per family (thesis chapters 4-6).

* :mod:`models.controllers.laws`: sliding surfaces and switched gains shared by every SMC;
* :mod:`models.controllers.position`: ``position_controller`` for the motor study (4.8-4.9);
* :mod:`models.controllers.pendulum`: ``pendulum_controller`` for the cart pendulum (5.3-5.5);
* :mod:`models.controllers.path`: ``path_controller``, the TAGV high-level controller (6.4-6.7);
* :mod:`models.controllers.kinematics`: ``inverse_kinematics``, yaw-rate command to motor speeds;
* :mod:`models.controllers.speed_loop`: ``speed_loop``, the per-track motor speed loop.
"""
