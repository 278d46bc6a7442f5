<?xml version="1.0"?>
<!--
  Flight-control system of the quadx (aircraft/aircraft/quadx/quadx.xml), run by JSBSim
  every integration step: attitude loops (roll, pitch angle) and a heading-rate loop over
  body-rate PID loops, a quad-X mixer in thrust space and a thrust-to-throttle
  linearisation for each electronic speed controller.

  INPUTS (set from outside; reset_to_initial_conditions() restores the defaults below)
    fcs/quadx/roll-cmd-rad         roll angle, rad, + right side down        [-0.785, 0.785]
    fcs/quadx/pitch-cmd-rad        pitch angle, rad, + nose up (- accelerates forward)
    fcs/quadx/yaw-rate-cmd-rps     heading rate d(psi)/dt, rad/s, + nose right [-3.5, 3.5]
    fcs/quadx/collective-cmd-norm  total thrust / static sea-level maximum thrust, 0..1
    fcs/quadx/engage               1 loops on (default); 0 loops off, each motor gets the
                                   collective, integrators reset
  OUTPUTS
    fcs/quadx/motor1-cmd-norm .. motor4-cmd-norm  thrust command of each motor, 0..1 of its
                                   static maximum (motor1 front right CCW, motor2 rear left
                                   CCW, motor3 front left CW, motor4 rear right CW)
    fcs/throttle-pos-norm[0..3]    ESC throttle = voltage fraction sent to each motor
    fcs/quadx/saturated            1 while a motor command is clipped at 0 or 1
    fcs/quadx/p-cmd-rps, q-cmd-rps, r-cmd-rps   body-rate commands of the attitude loops

  Euler angles are JSBSim's (3-2-1: psi, theta, phi).  The attitude loops command Euler
  angle rates (P gain times the angle error, plus the heading-rate input) and convert them
  to body rates with the kinematic relation
      p = phidot - psidot sin(theta)
      q = thetadot cos(phi) + psidot sin(phi) cos(theta)
      r = -thetadot sin(phi) + psidot cos(phi) cos(theta)
  so a heading-rate command turns the vehicle about the vertical even when it is tilted.

  Rate loops: PID on the body-rate error, derivative on the measured angular acceleration
  (no kick on set-point steps), integrator held while a motor is saturated and reset while
  disengaged or with the collective below 0.05 (on the ground).  Outputs are normalised
  torques in [-1, 1]; the mixer adds +-0.25 per unit to each motor's thrust command.
  Gains start from PX4's multicopter defaults (MC_ROLL_P 6.5, MC_ROLLRATE_P/I/D
  0.15/0.2/0.003, MC_YAWRATE_P/I 0.2/0.1) and were tuned on this model (whose thrust follows a
  command with a time constant of about 0.15 s): attitude P 4.0, rate P/I/D 0.3/0.2/0.015,
  yaw-rate P/I 2.0/0.1.  With them, at hover: a 10 deg roll step reaches 90 % in 0.37 s,
  stays inside 5 % after 0.40 s and 2 % after 0.87 s, no overshoot (pitch: 2.5 %, 0.39 s,
  0.93 s); a 90 deg/s heading-rate step is inside 5 % after 0.48 s, 1.6 % overshoot.
  The rate loops keep converging with 3 x these rate gains; the attitude loop overshoots
  23 % with 1.5 x its gain.

  Thrust to throttle: at J = 0 the propeller's thrust goes with rpm squared and the ideal
  DC motor's voltage is V = w/Kv + R (Q(w) Kv + I0), so the throttle that gives a thrust
  fraction u of the static maximum is
      throttle = A sqrt(u) + B u + C,  A = 0.52125, B = 0.46811, C = 0.01064
  (A = w_max/(Kv V_max), B = R Q_max Kv / V_max, C = R I0 / V_max with the motor and
  propeller constants of engine/quadx_motor_br2212_980kv.xml and
  engine/quadx_prop_apc10x47sf.xml, w_max = 7,560 rpm, Q_max = 0.1715 N m).  It is exact
  for a static propeller at sea-level density; in climb, fast flight or thinner air the
  same command gives less thrust and the outer loop's integrator takes up the difference.
-->
<system name="quadx FCS">

  <property value="1.0"> fcs/quadx/engage </property>
  <property value="0.0"> fcs/quadx/roll-cmd-rad </property>
  <property value="0.0"> fcs/quadx/pitch-cmd-rad </property>
  <property value="0.0"> fcs/quadx/yaw-rate-cmd-rps </property>
  <property value="0.0"> fcs/quadx/collective-cmd-norm </property>
  <property value="0.0"> fcs/quadx/saturated </property>
  <property value="0.0"> fcs/quadx/int-trigger </property>

  <!-- gains (properties so they can be read, and changed for experiments) -->
  <property value="4.0"> fcs/quadx/gain/roll-p </property>
  <property value="4.0"> fcs/quadx/gain/pitch-p </property>
  <property value="0.3"> fcs/quadx/gain/roll-rate-p </property>
  <property value="0.2"> fcs/quadx/gain/roll-rate-i </property>
  <property value="0.015"> fcs/quadx/gain/roll-rate-d </property>
  <property value="0.3"> fcs/quadx/gain/pitch-rate-p </property>
  <property value="0.2"> fcs/quadx/gain/pitch-rate-i </property>
  <property value="0.015"> fcs/quadx/gain/pitch-rate-d </property>
  <property value="2.0"> fcs/quadx/gain/yaw-rate-p </property>
  <property value="0.1"> fcs/quadx/gain/yaw-rate-i </property>

  <channel name="quadx integrator logic">
    <!-- -1 resets the rate integrators (disengaged, or collective below 0.05 as on the
         ground), +1 holds them (a motor saturated on the previous step), 0 integrates -->
    <fcs_function name="fcs/quadx/int-trigger">
      <function>
        <ifthen>
          <or>
            <lt> <property>fcs/quadx/engage</property> <value> 0.5 </value> </lt>
            <lt> <property>fcs/quadx/collective-cmd-norm</property> <value> 0.05 </value> </lt>
          </or>
          <value> -1 </value>
          <property>fcs/quadx/saturated</property>
        </ifthen>
      </function>
    </fcs_function>
  </channel>

  <channel name="quadx attitude">
    <pure_gain name="fcs/quadx/roll-cmd-lim-rad">
      <input>fcs/quadx/roll-cmd-rad</input>
      <gain> 1.0 </gain>
      <clipto> <min> -0.7854 </min> <max> 0.7854 </max> </clipto>
    </pure_gain>
    <pure_gain name="fcs/quadx/pitch-cmd-lim-rad">
      <input>fcs/quadx/pitch-cmd-rad</input>
      <gain> 1.0 </gain>
      <clipto> <min> -0.7854 </min> <max> 0.7854 </max> </clipto>
    </pure_gain>
    <pure_gain name="fcs/quadx/yaw-rate-cmd-lim-rps">
      <input>fcs/quadx/yaw-rate-cmd-rps</input>
      <gain> 1.0 </gain>
      <clipto> <min> -3.5 </min> <max> 3.5 </max> </clipto>
    </pure_gain>

    <summer name="fcs/quadx/roll-err-rad">
      <input>fcs/quadx/roll-cmd-lim-rad</input>
      <input>-attitude/phi-rad</input>
    </summer>
    <summer name="fcs/quadx/pitch-err-rad">
      <input>fcs/quadx/pitch-cmd-lim-rad</input>
      <input>-attitude/theta-rad</input>
    </summer>
    <pure_gain name="fcs/quadx/phi-dot-cmd-rps">
      <input>fcs/quadx/roll-err-rad</input>
      <gain>fcs/quadx/gain/roll-p</gain>
    </pure_gain>
    <pure_gain name="fcs/quadx/theta-dot-cmd-rps">
      <input>fcs/quadx/pitch-err-rad</input>
      <gain>fcs/quadx/gain/pitch-p</gain>
    </pure_gain>

    <fcs_function name="fcs/quadx/p-cmd-rps">
      <function>
        <difference>
          <property>fcs/quadx/phi-dot-cmd-rps</property>
          <product>
            <property>fcs/quadx/yaw-rate-cmd-lim-rps</property>
            <sin> <property>attitude/theta-rad</property> </sin>
          </product>
        </difference>
      </function>
      <clipto> <min> -3.8 </min> <max> 3.8 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/quadx/q-cmd-rps">
      <function>
        <sum>
          <product>
            <property>fcs/quadx/theta-dot-cmd-rps</property>
            <cos> <property>attitude/phi-rad</property> </cos>
          </product>
          <product>
            <property>fcs/quadx/yaw-rate-cmd-lim-rps</property>
            <sin> <property>attitude/phi-rad</property> </sin>
            <cos> <property>attitude/theta-rad</property> </cos>
          </product>
        </sum>
      </function>
      <clipto> <min> -3.8 </min> <max> 3.8 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/quadx/r-cmd-rps">
      <function>
        <sum>
          <product>
            <value> -1.0 </value>
            <property>fcs/quadx/theta-dot-cmd-rps</property>
            <sin> <property>attitude/phi-rad</property> </sin>
          </product>
          <product>
            <property>fcs/quadx/yaw-rate-cmd-lim-rps</property>
            <cos> <property>attitude/phi-rad</property> </cos>
            <cos> <property>attitude/theta-rad</property> </cos>
          </product>
        </sum>
      </function>
      <clipto> <min> -3.5 </min> <max> 3.5 </max> </clipto>
    </fcs_function>
  </channel>

  <channel name="quadx body rates">
    <summer name="fcs/quadx/p-err-rps">
      <input>fcs/quadx/p-cmd-rps</input>
      <input>-velocities/p-rad_sec</input>
    </summer>
    <pid name="fcs/quadx/roll-torque-pid">
      <input>fcs/quadx/p-err-rps</input>
      <kp>fcs/quadx/gain/roll-rate-p</kp>
      <ki type="trap">fcs/quadx/gain/roll-rate-i</ki>
      <kd>fcs/quadx/gain/roll-rate-d</kd>
      <pvdot>-accelerations/pdot-rad_sec2</pvdot>
      <trigger>fcs/quadx/int-trigger</trigger>
      <clipto> <min> -1.0 </min> <max> 1.0 </max> </clipto>
    </pid>
    <pure_gain name="fcs/quadx/roll-torque-norm">
      <input>fcs/quadx/roll-torque-pid</input>
      <gain>fcs/quadx/engage</gain>
    </pure_gain>
    <summer name="fcs/quadx/q-err-rps">
      <input>fcs/quadx/q-cmd-rps</input>
      <input>-velocities/q-rad_sec</input>
    </summer>
    <pid name="fcs/quadx/pitch-torque-pid">
      <input>fcs/quadx/q-err-rps</input>
      <kp>fcs/quadx/gain/pitch-rate-p</kp>
      <ki type="trap">fcs/quadx/gain/pitch-rate-i</ki>
      <kd>fcs/quadx/gain/pitch-rate-d</kd>
      <pvdot>-accelerations/qdot-rad_sec2</pvdot>
      <trigger>fcs/quadx/int-trigger</trigger>
      <clipto> <min> -1.0 </min> <max> 1.0 </max> </clipto>
    </pid>
    <pure_gain name="fcs/quadx/pitch-torque-norm">
      <input>fcs/quadx/pitch-torque-pid</input>
      <gain>fcs/quadx/engage</gain>
    </pure_gain>
    <summer name="fcs/quadx/r-err-rps">
      <input>fcs/quadx/r-cmd-rps</input>
      <input>-velocities/r-rad_sec</input>
    </summer>
    <pid name="fcs/quadx/yaw-torque-pid">
      <input>fcs/quadx/r-err-rps</input>
      <kp>fcs/quadx/gain/yaw-rate-p</kp>
      <ki type="trap">fcs/quadx/gain/yaw-rate-i</ki>
      <trigger>fcs/quadx/int-trigger</trigger>
      <clipto> <min> -0.5 </min> <max> 0.5 </max> </clipto>
    </pid>
    <pure_gain name="fcs/quadx/yaw-torque-norm">
      <input>fcs/quadx/yaw-torque-pid</input>
      <gain>fcs/quadx/engage</gain>
    </pure_gain>
  </channel>

  <channel name="quadx mixer">
    <!-- quad-X mixer in thrust space: collective + 0.25 x (roll, pitch, yaw) factors.
         + roll torque: left motors up; + pitch torque (nose up): front motors up;
         + yaw torque (nose right): the counter-clockwise propellers (motors 1, 2) up,
         their motors' reaction torque turning the frame clockwise seen from above. -->
    <fcs_function name="fcs/quadx/motor1-raw">
      <!-- motor1: front right, CCW; roll -1, pitch +1, yaw +1 -->
      <function>
        <sum>
          <property>fcs/quadx/collective-cmd-norm</property>
          <product> <value> -0.25 </value> <property>fcs/quadx/roll-torque-norm</property> </product>
          <product> <value> +0.25 </value> <property>fcs/quadx/pitch-torque-norm</property> </product>
          <product> <value> +0.25 </value> <property>fcs/quadx/yaw-torque-norm</property> </product>
        </sum>
      </function>
    </fcs_function>
    <pure_gain name="fcs/quadx/motor1-cmd-norm">
      <input>fcs/quadx/motor1-raw</input>
      <gain> 1.0 </gain>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
    </pure_gain>
    <fcs_function name="fcs/quadx/motor2-raw">
      <!-- motor2: rear left, CCW; roll +1, pitch -1, yaw +1 -->
      <function>
        <sum>
          <property>fcs/quadx/collective-cmd-norm</property>
          <product> <value> +0.25 </value> <property>fcs/quadx/roll-torque-norm</property> </product>
          <product> <value> -0.25 </value> <property>fcs/quadx/pitch-torque-norm</property> </product>
          <product> <value> +0.25 </value> <property>fcs/quadx/yaw-torque-norm</property> </product>
        </sum>
      </function>
    </fcs_function>
    <pure_gain name="fcs/quadx/motor2-cmd-norm">
      <input>fcs/quadx/motor2-raw</input>
      <gain> 1.0 </gain>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
    </pure_gain>
    <fcs_function name="fcs/quadx/motor3-raw">
      <!-- motor3: front left, CW; roll +1, pitch +1, yaw -1 -->
      <function>
        <sum>
          <property>fcs/quadx/collective-cmd-norm</property>
          <product> <value> +0.25 </value> <property>fcs/quadx/roll-torque-norm</property> </product>
          <product> <value> +0.25 </value> <property>fcs/quadx/pitch-torque-norm</property> </product>
          <product> <value> -0.25 </value> <property>fcs/quadx/yaw-torque-norm</property> </product>
        </sum>
      </function>
    </fcs_function>
    <pure_gain name="fcs/quadx/motor3-cmd-norm">
      <input>fcs/quadx/motor3-raw</input>
      <gain> 1.0 </gain>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
    </pure_gain>
    <fcs_function name="fcs/quadx/motor4-raw">
      <!-- motor4: rear right, CW; roll -1, pitch -1, yaw -1 -->
      <function>
        <sum>
          <property>fcs/quadx/collective-cmd-norm</property>
          <product> <value> -0.25 </value> <property>fcs/quadx/roll-torque-norm</property> </product>
          <product> <value> -0.25 </value> <property>fcs/quadx/pitch-torque-norm</property> </product>
          <product> <value> -0.25 </value> <property>fcs/quadx/yaw-torque-norm</property> </product>
        </sum>
      </function>
    </fcs_function>
    <pure_gain name="fcs/quadx/motor4-cmd-norm">
      <input>fcs/quadx/motor4-raw</input>
      <gain> 1.0 </gain>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
    </pure_gain>
    <fcs_function name="fcs/quadx/saturated">
      <function>
        <or>
          <gt> <property>fcs/quadx/motor1-raw</property> <value> 1.0 </value> </gt>
          <lt> <property>fcs/quadx/motor1-raw</property> <value> 0.0 </value> </lt>
          <gt> <property>fcs/quadx/motor2-raw</property> <value> 1.0 </value> </gt>
          <lt> <property>fcs/quadx/motor2-raw</property> <value> 0.0 </value> </lt>
          <gt> <property>fcs/quadx/motor3-raw</property> <value> 1.0 </value> </gt>
          <lt> <property>fcs/quadx/motor3-raw</property> <value> 0.0 </value> </lt>
          <gt> <property>fcs/quadx/motor4-raw</property> <value> 1.0 </value> </gt>
          <lt> <property>fcs/quadx/motor4-raw</property> <value> 0.0 </value> </lt>
        </or>
      </function>
    </fcs_function>
  </channel>

  <channel name="quadx ESC">
    <!-- thrust command to throttle (see the header), one per speed controller -->
    <fcs_function name="fcs/quadx/motor1-throttle">
      <function>
        <sum>
          <product> <value> 0.52125 </value> <sqrt> <property>fcs/quadx/motor1-cmd-norm</property> </sqrt> </product>
          <product> <value> 0.46811 </value> <property>fcs/quadx/motor1-cmd-norm</property> </product>
          <product>
            <value> 0.01064 </value>
            <gt> <property>fcs/quadx/motor1-cmd-norm</property> <value> 0.0 </value> </gt>
          </product>
        </sum>
      </function>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
      <output>fcs/throttle-pos-norm[0]</output>
    </fcs_function>
    <fcs_function name="fcs/quadx/motor2-throttle">
      <function>
        <sum>
          <product> <value> 0.52125 </value> <sqrt> <property>fcs/quadx/motor2-cmd-norm</property> </sqrt> </product>
          <product> <value> 0.46811 </value> <property>fcs/quadx/motor2-cmd-norm</property> </product>
          <product>
            <value> 0.01064 </value>
            <gt> <property>fcs/quadx/motor2-cmd-norm</property> <value> 0.0 </value> </gt>
          </product>
        </sum>
      </function>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
      <output>fcs/throttle-pos-norm[1]</output>
    </fcs_function>
    <fcs_function name="fcs/quadx/motor3-throttle">
      <function>
        <sum>
          <product> <value> 0.52125 </value> <sqrt> <property>fcs/quadx/motor3-cmd-norm</property> </sqrt> </product>
          <product> <value> 0.46811 </value> <property>fcs/quadx/motor3-cmd-norm</property> </product>
          <product>
            <value> 0.01064 </value>
            <gt> <property>fcs/quadx/motor3-cmd-norm</property> <value> 0.0 </value> </gt>
          </product>
        </sum>
      </function>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
      <output>fcs/throttle-pos-norm[2]</output>
    </fcs_function>
    <fcs_function name="fcs/quadx/motor4-throttle">
      <function>
        <sum>
          <product> <value> 0.52125 </value> <sqrt> <property>fcs/quadx/motor4-cmd-norm</property> </sqrt> </product>
          <product> <value> 0.46811 </value> <property>fcs/quadx/motor4-cmd-norm</property> </product>
          <product>
            <value> 0.01064 </value>
            <gt> <property>fcs/quadx/motor4-cmd-norm</property> <value> 0.0 </value> </gt>
          </product>
        </sum>
      </function>
      <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
      <output>fcs/throttle-pos-norm[3]</output>
    </fcs_function>
  </channel>

</system>
