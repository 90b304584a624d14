#!/bin/sh
# Make SROS2-style enclaves with the openssl CLI: one CA (identity and permissions, as
# `ros2 security` does), a governance document for domains 0-232 (no unauthenticated
# participant; discovery, liveliness and every topic's data and metadata encrypted), and
# for each NAME a folder OUT/NAME holding the six files `--ros-security-enclave` reads
# (docs/ROS2.md, "SROS2 / DDS-Security"). Each NAME may publish and subscribe the topics
# given as TOPICS (DDS names, e.g. "rt/cmd_vel rt/odom"; default every topic, "*").
#
#   scripts/sros2-enclave.sh OUT NAME... [-- TOPICS...]
set -euf
[ $# -ge 2 ] || { echo "usage: $0 OUT NAME... [-- TOPICS...]" >&2; exit 2; }
out=$1; shift
names=""
while [ $# -gt 0 ] && [ "$1" != "--" ]; do names="$names $1"; shift; done
[ $# -gt 0 ] && shift
topics=${*:-*}
mkdir -p "$out/ca"
ca="$out/ca"
umask 077
if [ ! -f "$ca/ca.key.pem" ]; then
  openssl ecparam -name prime256v1 -genkey -noout -out "$ca/ca.key.pem"
  openssl req -x509 -new -key "$ca/ca.key.pem" -out "$ca/ca.cert.pem" -days 3650 \
    -subj "/CN=sros2_ca" 2>/dev/null
fi
cat > "$ca/governance.xml" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>ENCRYPT</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
XML
sign() { openssl smime -sign -in "$1" -text -out "$2" -signer "$ca/ca.cert.pem" -inkey "$ca/ca.key.pem"; }
sign "$ca/governance.xml" "$ca/governance.p7s"
for n in $names; do
  d="$out/$n"
  mkdir -p "$d"
  openssl ecparam -name prime256v1 -genkey -noout -out "$d/key.ec.pem"
  # RustDDS reads the identity key as unencrypted PKCS#8.
  openssl pkcs8 -topk8 -nocrypt -in "$d/key.ec.pem" -out "$d/key.pem"
  rm "$d/key.ec.pem"
  openssl req -new -key "$d/key.pem" -out "$d/req.pem" -subj "/CN=$n" 2>/dev/null
  openssl x509 -req -in "$d/req.pem" -CA "$ca/ca.cert.pem" -CAkey "$ca/ca.key.pem" \
    -out "$d/cert.pem" -days 3650 -set_serial "$(od -An -N4 -tu4 /dev/urandom | tr -d ' ')" 2>/dev/null
  rm "$d/req.pem"
  t=""
  for x in $topics; do t="$t<topic>$x</topic>"; done
  cat > "$d/permissions.xml" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$n">
      <subject_name>CN=$n</subject_name>
      <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2100-01-01T00:00:00</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish><topics>$t</topics></publish>
        <subscribe><topics>$t</topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
XML
  sign "$d/permissions.xml" "$d/permissions.p7s"
  cp "$ca/ca.cert.pem" "$d/identity_ca.cert.pem"
  cp "$ca/ca.cert.pem" "$d/permissions_ca.cert.pem"
  cp "$ca/governance.p7s" "$d/governance.p7s"
done
