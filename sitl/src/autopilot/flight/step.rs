//! One control step of the flight logic: collision, auto-disarm, landing disarm, offboard loss
//! failsafe, then the guidance ramps (climb, return, descent, a client's setpoint) that say what
//! the controller tracks until the next step.

use mavlink::dialects::ardupilotmega::MavSeverity;

use super::guidance::{external_lifts, Guidance};
use super::types::{boot_mode_after_land, notice, Actuation, Clock, VehicleView};
use super::{FlightLogic, RTL_ARRIVED_M, TAKEOFF_REACHED_M};
use crate::contract::geometry::Vec3;
use crate::contract::modes::Mode;
use crate::contract::Profile;
use crate::state::Setpoint;

impl FlightLogic {
    fn offboard_loss(&mut self, v: &VehicleView) {
        let action = self.params.offboard_loss_action();
        let (mode, name) = match action {
            3 => (Some(Mode::Rtl), "Return"),
            4 => (Some(Mode::Land), "Land"),
            5 => (Some(Mode::Hold), "Hold"),
            6 | 7 => (None, "Disarm"),
            _ => (Some(Mode::Position), "Position"),
        };
        self.counters.failsafes += 1;
        self.notices.push(notice(
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("Failsafe: offboard signal lost, activating {name}"),
        ));
        match mode {
            Some(m) => self.set_mode(m, v),
            None => self.disarm(" (failsafe)"),
        }
        self.failsafe = true;
    }

    /// One control step at `clock`: failsafes, sequences, auto-disarm. Returns what the sim
    /// should do until the next call.
    pub fn update(&mut self, clock: Clock, v: &VehicleView) -> Actuation {
        let dt = self
            .last_sim_s
            .map(|t| (clock.sim_s - t).clamp(0.0, 0.1))
            .unwrap_or(0.0);
        self.last_sim_s = Some(clock.sim_s);
        self.landed = v.on_ground;

        if v.crashed && !self.crashed {
            self.crashed = true;
            self.counters.collisions += 1;
            self.notices.push(notice(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                // <= 50 characters: the STATUSTEXT field.
                format!(
                    "Collision: crashed at N {:.1} E {:.1} alt {:.1} m",
                    v.pos_ned_m.x, v.pos_ned_m.y, -v.pos_ned_m.z
                ),
            ));
            self.disarm(" (crash)");
        }
        let idle = Actuation {
            motors_on: false,
            setpoint: Setpoint {
                pos_ned_m: Some(v.pos_ned_m),
                yaw_rad: Some(v.yaw_rad),
                ..Default::default()
            },
        };
        if !self.armed || self.crashed {
            return idle;
        }

        if !v.on_ground {
            self.took_off = true;
            self.touched_down_sim_s = None;
        }
        // Auto-disarm: armed but never took off. PX4's waits for the client (wall clock);
        // ArduCopter counts DISARM_DELAY on its own clock (`ArduCopter/motors.cpp`,
        // auto_disarm_check: millis() is simulated time in its SITL).
        let climbing = matches!(self.guidance, Guidance::Climb { .. });
        if !self.took_off && !climbing && v.on_ground {
            let wants_up = matches!(self.guidance, Guidance::External { sp, .. }
                if self.profile == Profile::Px4 && external_lifts(&sp, v));
            let (now_s, armed_at) = match self.profile {
                Profile::Px4 => (clock.wall_s, self.armed_at_wall_s),
                Profile::ArduPilot => (clock.sim_s, self.armed_at_sim_s),
            };
            if let (Some(limit), Some(at)) = (self.params.disarm_preflight_s(), armed_at) {
                if !wants_up && now_s - at > limit {
                    self.disarm(": not taken off");
                    return idle;
                }
            }
        }
        // Landed after flying: disarm after the land delay (the vehicle's own: sim time).
        if self.took_off && v.on_ground && !climbing {
            let since = *self.touched_down_sim_s.get_or_insert(clock.sim_s);
            if let Some(limit) = self.params.disarm_land_s() {
                if clock.sim_s - since >= limit {
                    self.disarm(": landed");
                    if matches!(
                        self.mode,
                        Mode::Land | Mode::Rtl | Mode::Takeoff | Mode::Mission
                    ) {
                        self.mode = boot_mode_after_land(self.profile);
                        self.guidance = Guidance::Hold {
                            pos: v.pos_ned_m,
                            yaw: v.yaw_rad,
                        };
                    }
                    return idle;
                }
            }
        }
        // Offboard loss (waits for the client: wall clock).
        if self.mode == Mode::Offboard
            && self
                .stream
                .lost(clock.wall_s, self.params.offboard_loss_s())
        {
            self.offboard_loss(v);
            if !self.armed {
                return idle;
            }
        }

        let act = self.guide(dt, clock, v);
        // Armed on the ground with nothing asking to lift: spool idle (motors stopped here).
        if v.on_ground && !self.guidance.lifting(self.profile, &act.setpoint, v) {
            return Actuation {
                motors_on: false,
                ..act
            };
        }
        act
    }

    fn guide(&mut self, dt: f64, clock: Clock, v: &VehicleView) -> Actuation {
        let setpoint = match self.guidance {
            Guidance::Hold { pos, yaw } => Setpoint {
                pos_ned_m: Some(pos),
                yaw_rad: Some(yaw),
                ..Default::default()
            },
            Guidance::Climb {
                xy,
                z_sp,
                z_goal,
                yaw,
                then_return,
            } => self.climb_step(dt, v, xy, (z_sp, z_goal), yaw, then_return),
            Guidance::Return { sp, goal, yaw } => self.return_step(dt, v, sp, goal, yaw),
            Guidance::Descend { xy, z_sp, yaw } => self.descend_step(dt, v, xy, z_sp, yaw),
            Guidance::External { sp, at_wall_s } => {
                // ArduPilot: a velocity / acceleration target stops after GUID_TIMEOUT.
                if self.profile == Profile::ArduPilot
                    && sp.velocity_only
                    && clock.wall_s - at_wall_s > self.params.guided_timeout_s()
                {
                    self.guidance = Guidance::Hold {
                        pos: v.pos_ned_m,
                        yaw: v.yaw_rad,
                    };
                    return self.guide(dt, clock, v);
                }
                let mut s = sp.setpoint;
                let vmax = self.params.xy_vel_max_mps();
                if let Some(vel) = s.vel_ned_mps.as_mut() {
                    let h = (vel.x * vel.x + vel.y * vel.y).sqrt();
                    if h > vmax {
                        vel.x *= vmax / h;
                        vel.y *= vmax / h;
                    }
                }
                if s.yaw_rad.is_none() && s.yaw_rate_radps.is_none() {
                    s.yaw_rad = Some(v.yaw_rad);
                }
                s
            }
        };
        Actuation {
            motors_on: true,
            setpoint,
        }
    }

    /// A take-off or RTL climb ramps `z_sp` towards `z_goal` (`z`: the pair); at the goal it
    /// holds (take-off) or starts the return leg (RTL).
    fn climb_step(
        &mut self,
        dt: f64,
        v: &VehicleView,
        xy: [f64; 2],
        z: (f64, f64),
        yaw: f64,
        then_return: bool,
    ) -> Setpoint {
        let (z_sp, z_goal) = z;
        let speed = if then_return {
            self.params.climb_speed_mps()
        } else {
            self.params.takeoff_speed_mps()
        };
        let z_next = if z_goal < z_sp {
            (z_sp - speed * dt).max(z_goal)
        } else {
            (z_sp + speed * dt).min(z_goal)
        };
        let done =
            (z_next - z_goal).abs() < 1e-9 && (v.pos_ned_m.z - z_goal).abs() < TAKEOFF_REACHED_M;
        if done {
            let pos = Vec3::new(xy[0], xy[1], z_goal);
            if then_return {
                self.guidance = Guidance::Return {
                    sp: pos,
                    goal: [self.home_ned_m.x, self.home_ned_m.y],
                    yaw,
                };
            } else {
                self.notices
                    .push(notice(MavSeverity::MAV_SEVERITY_INFO, "Takeoff complete"));
                self.guidance = Guidance::Hold { pos, yaw };
                if self.mode == Mode::Takeoff {
                    self.mode = Mode::Hold;
                }
            }
        } else {
            self.guidance = Guidance::Climb {
                xy,
                z_sp: z_next,
                z_goal,
                yaw,
                then_return,
            };
        }
        let climbing = (z_next - z_goal).abs() > 1e-9;
        Setpoint {
            pos_ned_m: Some(Vec3::new(xy[0], xy[1], z_next)),
            vel_ned_mps: Some(Vec3::new(
                0.0,
                0.0,
                if climbing {
                    -speed.copysign(z_sp - z_goal)
                } else {
                    0.0
                },
            )),
            yaw_rad: Some(yaw),
            ..Default::default()
        }
    }

    /// RTL's return leg: ramp `sp` horizontally towards `goal` at the cruise speed; over it,
    /// descend.
    fn return_step(
        &mut self,
        dt: f64,
        v: &VehicleView,
        sp: Vec3,
        goal: [f64; 2],
        yaw: f64,
    ) -> Setpoint {
        let to = nalgebra::Vector2::new(goal[0] - sp.x, goal[1] - sp.y);
        let step = self.params.cruise_mps() * dt;
        let next = if to.norm() <= step {
            Vec3::new(goal[0], goal[1], sp.z)
        } else {
            let d = to.normalize() * step;
            Vec3::new(sp.x + d.x, sp.y + d.y, sp.z)
        };
        let horiz = nalgebra::Vector2::new(goal[0] - v.pos_ned_m.x, goal[1] - v.pos_ned_m.y);
        if next.x == goal[0] && next.y == goal[1] && horiz.norm() < RTL_ARRIVED_M {
            self.guidance = Guidance::Descend {
                xy: goal,
                z_sp: sp.z,
                yaw,
            };
        } else {
            self.guidance = Guidance::Return {
                sp: next,
                goal,
                yaw,
            };
        }
        Setpoint {
            pos_ned_m: Some(next),
            yaw_rad: Some(yaw),
            ..Default::default()
        }
    }

    /// A descent at the landing speed above `xy`.
    fn descend_step(
        &mut self,
        dt: f64,
        v: &VehicleView,
        xy: [f64; 2],
        z_sp: f64,
        yaw: f64,
    ) -> Setpoint {
        let speed = self.params.land_speed_mps();
        // The ramp never runs more than a metre below the vehicle (it is on the floor).
        let z_next = (z_sp + speed * dt).min(v.pos_ned_m.z + 1.0);
        self.guidance = Guidance::Descend {
            xy,
            z_sp: z_next,
            yaw,
        };
        Setpoint {
            pos_ned_m: Some(Vec3::new(xy[0], xy[1], z_next)),
            vel_ned_mps: Some(Vec3::new(0.0, 0.0, speed)),
            yaw_rad: Some(yaw),
            ..Default::default()
        }
    }
}
