<?xml version="1.0"?>
<!--
  mav_wing: a swinglet-class flying wing for mav's 6-DoF flight model (docs/model.md section 13).
  Written for mav (MIT, like the rest of mav); no part of it is copied from another airframe file.

  Source of the aerodynamic model: R. W. Beard and T. W. McLain, "Small Unmanned Aircraft: Theory
  and Practice", Princeton University Press, 2012, Appendix E, Table E.2 (the Zagi flying wing), with
  the lift, drag and propulsion models of its chapter 4 (eqs. 4.9-4.11 and 4.18). The coefficients
  are nondimensional and kept as printed; mass, inertia, planform and propeller are scaled to the
  swinglet (senseFly: about 0.5 kg, 0.8 m span, cruise near 10 m/s):

    Zagi (Table E.2)                    mav_wing (this file)
    m    1.56 kg                        0.50 kg
    b    1.4224 m                       0.80 m
    S    0.2589 m2                      0.20 m2 (mav's choice: cruise CL about 0.4 at 10 m/s)
    c    0.3302 m                       0.25 m (S / b)
    Jx, Jy, Jz, Jxz  0.1147, 0.0576,    times (0.50 / 1.56) (0.80 / 1.4224)^2 = 0.1014:
         0.1712, 0.0015 kg m2           0.01163, 0.00584, 0.01736, 0.000152 kg m2
    S_prop 0.0314 m2                    0.00993 m2 (times (0.80 / 1.4224)^2)
    k_motor 20 m/s                      25 m/s (mav's choice: a 2 m/s climb at 10 m/s within full throttle)
    C_prop 1.0, e 0.9                   same

  Longitudinal (Table E.2): C_L0 0.09167, C_L_alpha 3.5016, C_L_q 2.8932, C_L_de 0.2724,
    C_D_p 0.0254 (parasitic; C_D(alpha) = C_D_p + (C_L0 + C_L_alpha alpha)^2 / (pi e AR), eq. 4.11),
    C_D_q 0, C_D_de 0.3045 (the book's term, C_D_de de, is linear and would lower the drag at the
    trim's negative deflection; mav reads it as C_D_de de^2, even in de, equal to it at 1 rad),
    C_m0 -0.02338, C_m_alpha -0.5675, C_m_q -1.3990, C_m_de -0.3254,
    stall blending M 50, alpha0 0.4712 rad (eq. 4.10: lift blends to a flat plate, 2 sign(a) sin^2 a cos a;
    mav also blends drag to 2 sin^2 a with the same sigma, which the book leaves linear).
  Lateral (Table E.2): C_Y_beta -0.07359, C_Y_p 0, C_Y_r 0, C_Y_da 0,
    C_l_beta -0.02854, C_l_p -0.3209, C_l_r 0.03066, C_l_da 0.1682,
    C_n_beta 0.00040, C_n_p -0.01297, C_n_r -0.00434, C_n_da -0.00328.
  Except: C_n_beta and C_n_r. The Zagi's (0.00040, -0.00434) leave the wing with no weathercock
    stability, and in JSBSim its sideslip diverged in every banked turn (mav measured 65 degrees of
    sideslip 10 s into a 5 deg/s turn, the nose yawing left while the wing banked right). A swinglet
    carries vertical fins; mav takes C_n_beta 0.25 and C_n_r -0.35 from the other column of the same
    Table E.2 (the Aerosonde), which holds the sideslip under a degree in coordinated turns.
  A flying wing has no rudder: elevons give pitch (fcs/elevator-cmd-norm) and roll
  (fcs/aileron-cmd-norm), each deflecting up to 30 degrees.

  Propulsion (eq. 4.18): T = 0.5 rho S_prop C_prop ((k_motor dt)^2 - V^2), along the body x axis
  through the centre of gravity, an external force whose magnitude a flight-control function computes
  from fcs/throttle-cmd-norm (dt in [0, 1]). No engine or propeller model: the thrust answers the
  throttle at once, so a trim is three equations in three unknowns (alpha, elevator, throttle).

  Units: the file states SI units where JSBSim accepts them; the functions below work in JSBSim's
  own (psf, ft2, ft, lbf), converting with 515.379 (slug/ft3 to kg/m3), 0.3048 (ft to m) and
  0.224809 (N to lbf).
-->
<fdm_config name="mav_wing" version="2.0" release="BETA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>mav</author>
    <filecreationdate>2026-12-22</filecreationdate>
    <version>1.0</version>
    <description>Swinglet-class flying wing (0.5 kg, 0.8 m span, 10 m/s cruise); Zagi coefficients of
      Beard and McLain (2012), Appendix E, scaled.</description>
    <reference refID="Beard2012" author="R. W. Beard and T. W. McLain"
               title="Small Unmanned Aircraft: Theory and Practice, Appendix E" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.20 </wingarea>
    <wingspan unit="M"> 0.80 </wingspan>
    <chord unit="M"> 0.25 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.0 </vtailarea>
    <vtailarm unit="M"> 0.0 </vtailarm>
    <!-- structural frame: x aft, y right, z up; the coefficients are about the centre of gravity -->
    <location name="AERORP" unit="M"> <x> 0.10 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.0 </x> <y> 0 </y> <z> 0.02 </z> </location>
    <location name="VRP" unit="M"> <x> 0.10 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.01163 </ixx>
    <iyy unit="KG*M2"> 0.00584 </iyy>
    <izz unit="KG*M2"> 0.01736 </izz>
    <ixz unit="KG*M2"> 0.000152 </ixz>
    <emptywt unit="KG"> 0.50 </emptywt>
    <location name="CG" unit="M"> <x> 0.10 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- skids for JSBSim's ground model only: mav ends an epoch when the aircraft reaches the ground -->
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> 0.0 </x> <y> 0 </y> <z> -0.03 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 500 </spring_coeff> <damping_coeff unit="N/M/SEC"> 50 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_TIP">
      <location unit="M"> <x> 0.20 </x> <y> -0.40 </y> <z> -0.01 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 500 </spring_coeff> <damping_coeff unit="N/M/SEC"> 50 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_TIP">
      <location unit="M"> <x> 0.20 </x> <y> 0.40 </y> <z> -0.01 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 500 </spring_coeff> <damping_coeff unit="N/M/SEC"> 50 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion/>

  <external_reactions>
    <force name="thrust" frame="BODY" unit="LBS">
      <location unit="M"> <x> 0.10 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
  </external_reactions>

  <flight_control name="mav_wing">
    <property value="0.0">fcs/throttle-cmd-norm</property>
    <channel name="Pitch">
      <aerosurface_scale name="fcs/elevon-pitch">
        <input>fcs/elevator-cmd-norm</input>
        <range> <min> -0.5236 </min> <max> 0.5236 </max> </range>
        <output>fcs/elevator-pos-rad</output>
      </aerosurface_scale>
    </channel>
    <channel name="Roll">
      <aerosurface_scale name="fcs/elevon-roll">
        <input>fcs/aileron-cmd-norm</input>
        <range> <min> -0.5236 </min> <max> 0.5236 </max> </range>
        <output>fcs/left-aileron-pos-rad</output>
      </aerosurface_scale>
    </channel>
    <channel name="Throttle">
      <fcs_function name="fcs/thrust-lbs">
        <!-- 0.224809 * 0.5 * (515.379 rho) * S_prop * C_prop * ((k_motor dt)^2 - (0.3048 V)^2) -->
        <function>
          <product>
            <value> 0.575254 </value> <!-- 0.224809 * 0.5 * 515.379 * 0.00993 * 1.0 -->
            <property>atmosphere/rho-slugs_ft3</property>
            <difference>
              <product>
                <value> 625.0 </value> <!-- k_motor^2 -->
                <property>fcs/throttle-cmd-norm</property>
                <property>fcs/throttle-cmd-norm</property>
              </product>
              <product>
                <value> 0.09290304 </value> <!-- 0.3048^2 -->
                <property>velocities/vt-fps</property>
                <property>velocities/vt-fps</property>
              </product>
            </difference>
          </product>
        </function>
        <output>external_reactions/thrust/magnitude</output>
      </fcs_function>
    </channel>
  </flight_control>

  <aerodynamics>
    <axis name="LIFT">
      <function name="aero/force/lift">
        <description>Lift: C_L(alpha) (eq. 4.9-4.10) + C_L_q c/(2V) q + C_L_de de</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <table>
              <independentVar lookup="row">aero/alpha-rad</independentVar>
              <tableData>
             -1.5708  -0.0000
             -1.0472  -0.7500
             -0.7854  -0.7071
             -0.5934  -0.5217
             -0.5585  -0.4937
             -0.5236  -0.5218
             -0.4887  -0.7513
             -0.4538  -1.1574
             -0.4189  -1.3020
             -0.3840  -1.2403
             -0.3491  -1.1286
             -0.3142  -1.0081
             -0.2793  -0.8861
             -0.2443  -0.7639
             -0.2094  -0.6417
             -0.1745  -0.5195
             -0.1396  -0.3972
             -0.1047  -0.2750
             -0.0698  -0.1528
             -0.0349  -0.0306
              0.0000   0.0917
              0.0349   0.2139
              0.0698   0.3361
              0.1047   0.4584
              0.1396   0.5806
              0.1745   0.7028
              0.2094   0.8250
              0.2443   0.9473
              0.2793   1.0694
              0.3142   1.1913
              0.3491   1.3115
              0.3840   1.4214
              0.4189   1.4729
              0.4538   1.2866
              0.4887   0.8052
              0.5236   0.5343
              0.5585   0.4960
              0.5934   0.5221
              0.7854   0.7071
              1.0472   0.7500
              1.5708   0.0000
              </tableData>
            </table>
            <product> <value> 2.8932 </value> <property>aero/ci2vel</property>
                      <property>velocities/q-aero-rad_sec</property> </product>
            <product> <value> 0.2724 </value> <property>fcs/elevator-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/drag">
        <description>Drag: C_D(alpha) (eq. 4.11, blended past the stall) + C_D_de de^2</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <table>
              <independentVar lookup="row">aero/alpha-rad</independentVar>
              <tableData>
             -1.5708   2.0000
             -1.0472   1.5000
             -0.7854   1.0000
             -0.5934   0.6250
             -0.5585   0.5597
             -0.5236   0.4905
             -0.4887   0.4039
             -0.4538   0.3060
             -0.4189   0.2410
             -0.3840   0.1999
             -0.3491   0.1668
             -0.3142   0.1378
             -0.2793   0.1122
             -0.2443   0.0899
             -0.2094   0.0709
             -0.1745   0.0552
             -0.1396   0.0428
             -0.1047   0.0338
             -0.0698   0.0280
             -0.0349   0.0255
              0.0000   0.0263
              0.0349   0.0305
              0.0698   0.0379
              0.1047   0.0486
              0.1396   0.0627
              0.1745   0.0800
              0.2094   0.1006
              0.2443   0.1246
              0.2793   0.1518
              0.3142   0.1824
              0.3491   0.2163
              0.3840   0.2537
              0.4189   0.2963
              0.4538   0.3514
              0.4887   0.4243
              0.5236   0.4956
              0.5585   0.5607
              0.5934   0.6252
              0.7854   1.0000
              1.0472   1.5000
              1.5708   2.0000
              </tableData>
            </table>
            <product> <value> 0.3045 </value> <property>fcs/elevator-pos-rad</property>
                      <property>fcs/elevator-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description>Side force: C_Y_beta beta</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <value> -0.07359 </value>
          <property>aero/beta-rad</property>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll">
        <description>Roll: C_l_beta beta + C_l_p b/(2V) p + C_l_r b/(2V) r + C_l_da da</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> -0.02854 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.3209 </value> <property>aero/bi2vel</property>
                      <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> 0.03066 </value> <property>aero/bi2vel</property>
                      <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.1682 </value> <property>fcs/left-aileron-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch">
        <description>Pitch: C_m0 + C_m_alpha alpha + C_m_q c/(2V) q + C_m_de de</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <value> -0.02338 </value>
            <product> <value> -0.5675 </value> <property>aero/alpha-rad</property> </product>
            <product> <value> -1.3990 </value> <property>aero/ci2vel</property>
                      <property>velocities/q-aero-rad_sec</property> </product>
            <product> <value> -0.3254 </value> <property>fcs/elevator-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw">
        <description>Yaw (C_n_beta and C_n_r of the Aerosonde, see the header): C_n_beta beta + C_n_p b/(2V) p + C_n_r b/(2V) r + C_n_da da</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> 0.25 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.01297 </value> <property>aero/bi2vel</property>
                      <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> -0.35 </value> <property>aero/bi2vel</property>
                      <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> -0.00328 </value> <property>fcs/left-aileron-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
