<?xml version="1.0"?>
<!--
  reckon's own MAVLink messages: raw DVL and heading samples, the calibration
  state and the navigation status. Recorded in the tlog next to the autopilot
  traffic so that a run can be replayed, and plottable by any GCS that loads
  the dialect.

  Message ids 42900-42904: free in common.xml, ardupilotmega.xml and all their
  includes (icarous uses 42000-42001; tests/link pins the absence of clashes).
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="RECKON_SURFACE_STATE">
      <description>State of reckon's surfacing state machine.</description>
      <entry value="0" name="RECKON_SURFACE_STATE_UNKNOWN">
        <description>No depth information yet.</description>
      </entry>
      <entry value="1" name="RECKON_SURFACE_STATE_SUBMERGED">
        <description>Below the surface.</description>
      </entry>
      <entry value="2" name="RECKON_SURFACE_STATE_SURFACED">
        <description>At the surface, GPS not (yet) good enough.</description>
      </entry>
      <entry value="3" name="RECKON_SURFACE_STATE_SURFACED_GOOD_FIX">
        <description>At the surface with a fix that passed every gate for the dwell time.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="42900" name="RECKON_DVL_RAW">
      <description>One raw DVL bottom-track report, already mapped into the vehicle body frame (FRD).</description>
      <field type="uint64_t" name="time_usec" units="us">Host time of reception (monotonic, reckon's clock).</field>
      <field type="float" name="vx" units="m/s">Velocity over the seabed, body forward.</field>
      <field type="float" name="vy" units="m/s">Velocity over the seabed, body starboard.</field>
      <field type="float" name="vz" units="m/s">Velocity over the seabed, body down.</field>
      <field type="float" name="fom" units="m/s">Figure of merit reported by the DVL; NaN if not given.</field>
      <field type="float" name="altitude" units="m">Altitude above the seabed; NaN if not given.</field>
      <field type="uint8_t" name="valid">1 if the DVL reports the velocity valid (bottom lock), 0 otherwise.</field>
    </message>
    <message id="42901" name="RECKON_HEADING_RAW">
      <description>One raw heading report (true heading).</description>
      <field type="uint64_t" name="time_usec" units="us">Host time of reception (monotonic, reckon's clock).</field>
      <field type="float" name="heading" units="deg">True heading, clockwise from north, [0, 360).</field>
      <field type="float" name="roll" units="deg">Roll; NaN if not given.</field>
      <field type="float" name="pitch" units="deg">Pitch; NaN if not given.</field>
      <field type="uint8_t" name="valid">1 if the device flags the heading valid, 0 otherwise.</field>
    </message>
    <message id="42902" name="RECKON_CALIBRATION">
      <description>The DVL calibration (scale factor k and misalignment beta) identified or in use.</description>
      <field type="uint64_t" name="time_usec" units="us">Host time of the identification.</field>
      <field type="float" name="k">Scale factor: true speed = k x measured speed.</field>
      <field type="float" name="beta" units="deg">Misalignment between heading reference and DVL, positive to the right.</field>
      <field type="float" name="k_sigma">1-sigma uncertainty of k.</field>
      <field type="float" name="beta_sigma" units="deg">1-sigma uncertainty of beta.</field>
      <field type="uint32_t" name="baselines">Number of GPS baselines used in the identification.</field>
      <field type="uint8_t" name="adopted">1 if this estimate replaced the one in use, 0 otherwise; 2: the calibration restored from the state file at start (installed, announced, not a new estimate).</field>
    </message>
    <message id="42903" name="RECKON_NAV_STATUS">
      <description>reckon's navigation status, sent at about 1 Hz.</description>
      <field type="uint64_t" name="time_usec" units="us">Host time of the solution.</field>
      <field type="float" name="horizontal_sigma" units="m">1-sigma horizontal position uncertainty (per axis).</field>
      <field type="float" name="distance" units="m">Distance travelled since the last origin reset.</field>
      <field type="uint8_t" name="surface_state" enum="RECKON_SURFACE_STATE">Surfacing state.</field>
      <field type="uint8_t" name="bottom_lock">1 if the last step integrated a valid DVL velocity.</field>
      <field type="uint8_t" name="reset_counter">Bumped on every origin reset (wraps).</field>
    </message>
    <message id="42904" name="RECKON_RESUME">
      <description>Dead reckoning resumed after a restart from the persisted navigation state: the position held, its sigma grown by the lost-lock speed times the outage. Recorded so that a replay resumes identically.</description>
      <field type="uint64_t" name="time_usec" units="us">Host time at which reckon resumed (monotonic, reckon's clock).</field>
      <field type="double" name="lat" units="deg">Latitude of the persisted solution (WGS-84).</field>
      <field type="double" name="lon" units="deg">Longitude of the persisted solution (WGS-84).</field>
      <field type="float" name="horizontal_sigma" units="m">1-sigma horizontal uncertainty (per axis) of the persisted solution, before growth.</field>
      <field type="float" name="outage" units="s">UTC time between the persisted solution and the resume.</field>
      <field type="uint8_t" name="reset_counter">Reset counter of the persisted solution (the resume bumps it).</field>
    </message>
  </messages>
</mavlink>
