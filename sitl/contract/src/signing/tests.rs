//! Unit tests of `signing`.

use super::*;
use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};

/// 2026-01-01T00:00:00Z.
const NOW_US: u64 = 1_767_225_600 * 1_000_000;

fn key() -> SigningKey {
    SigningKey::from_passphrase("correct horse battery staple")
}

fn header() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 7,
    }
}

fn signed_heartbeat(signer: &mut Signer, now_us: u64) -> Vec<u8> {
    let mut out = Vec::new();
    signer.encode(
        header(),
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        now_us,
        &mut out,
    );
    out
}

#[test]
fn a_signed_frame_verifies_with_its_link_id_and_timestamp() {
    // GIVEN a signer and a verifier sharing a key
    let mut signer = Signer::new(&key(), 3);
    let mut verifier = Verifier::new(&key(), false);
    // WHEN a heartbeat is signed and verified
    let frame = signed_heartbeat(&mut signer, NOW_US);
    let r = verifier.verify(&frame, NOW_US);
    // THEN it is accepted, with our link id and the current timestamp
    assert_eq!(
        r,
        Ok(Accepted::Signed {
            link_id: 3,
            timestamp: signing_timestamp(NOW_US)
        })
    );
    assert!(raw_of(&frame).has_valid_crc::<MavMessage>());
}

#[test]
fn rust_mavlinks_own_verifier_accepts_our_frames_and_we_accept_its() {
    // GIVEN our signer at the real time (the crate reads the system clock and rejects new
    // streams a minute behind it)
    let data = mavlink::SigningData::from_config(key().to_mavlink_config(4, true, false));
    let mut signer = Signer::new(&key(), 3);
    let ours = signed_heartbeat(&mut signer, unix_now_us());
    // WHEN the crate verifies it THEN accepted
    assert!(data.verify_signature(&raw_of(&ours)));
    // AND a frame the crate signs is accepted by our verifier
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header(), &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    data.sign_message(&mut raw);
    let mut verifier = Verifier::new(&key(), false);
    assert!(matches!(
        verifier.verify_raw(&raw, unix_now_us()),
        Ok(Accepted::Signed { link_id: 4, .. })
    ));
}

fn raw_of(frame: &[u8]) -> MAVLinkV2MessageRaw {
    let mut buf = [0u8; mavlink::consts::MAX_FRAME_SIZE];
    buf[..frame.len()].copy_from_slice(frame);
    MAVLinkV2MessageRaw::from_bytes_unparsed(buf)
}

#[test]
fn a_flipped_byte_anywhere_is_rejected() {
    // GIVEN a good signed frame
    let mut signer = Signer::new(&key(), 0);
    let frame = signed_heartbeat(&mut signer, NOW_US);
    // WHEN any byte after the start byte and flags is flipped (each on a fresh verifier)
    for i in 3..frame.len() {
        let mut bad = frame.clone();
        bad[i] ^= 0x20;
        let mut verifier = Verifier::new(&key(), false);
        let r = verifier.verify(&bad, NOW_US);
        // THEN it is rejected (a flipped length byte makes it malformed or mis-signed)
        assert!(r.is_err(), "byte {i} flipped was accepted: {r:?}");
    }
}

#[test]
fn another_key_is_rejected() {
    // GIVEN a frame signed with another key
    let mut signer = Signer::new(&SigningKey::from_passphrase("other"), 0);
    let frame = signed_heartbeat(&mut signer, NOW_US);
    // WHEN verified with ours THEN bad signature, counted
    let mut verifier = Verifier::new(&key(), true);
    assert_eq!(verifier.verify(&frame, NOW_US), Err(Rejected::BadSignature));
    assert_eq!(verifier.counts().bad_signature, 1);
}

#[test]
fn a_replayed_frame_and_an_older_one_are_rejected() {
    // GIVEN two frames signed in order, the second accepted
    let mut signer = Signer::new(&key(), 1);
    let first = signed_heartbeat(&mut signer, NOW_US);
    let second = signed_heartbeat(&mut signer, NOW_US);
    let mut verifier = Verifier::new(&key(), false);
    assert!(verifier.verify(&second, NOW_US).is_ok());
    // WHEN the same frame comes again THEN replay
    assert!(matches!(
        verifier.verify(&second, NOW_US + 5),
        Err(Rejected::Replayed { .. })
    ));
    // WHEN the older frame comes after it THEN rejected as old
    assert!(matches!(
        verifier.verify(&first, NOW_US + 5),
        Err(Rejected::Replayed { .. })
    ));
    assert_eq!(verifier.counts().replayed, 2);
}

#[test]
fn a_stream_opened_more_than_a_minute_behind_is_stale() {
    // GIVEN a frame signed 61 s before the verifier's clock
    let mut signer = Signer::new(&key(), 0);
    let old = signed_heartbeat(&mut signer, NOW_US - 61_000_000);
    let mut verifier = Verifier::new(&key(), false);
    // WHEN verified THEN stale
    assert!(matches!(
        verifier.verify(&old, NOW_US),
        Err(Rejected::Stale { .. })
    ));
    // AND 59 s behind is still accepted (the spec's limit is one minute)
    let mut signer = Signer::new(&key(), 1);
    let recent = signed_heartbeat(&mut signer, NOW_US - 59_000_000);
    assert!(verifier.verify(&recent, NOW_US).is_ok());
}

#[test]
fn the_local_timestamp_follows_accepted_frames_when_the_clock_lags() {
    // GIVEN a verifier whose clock is unset (1970) that accepted a frame from 2026
    let mut signer = Signer::new(&key(), 0);
    let mut verifier = Verifier::new(&key(), false);
    assert!(verifier
        .verify(&signed_heartbeat(&mut signer, NOW_US), 0)
        .is_ok());
    // WHEN a new stream opens two minutes before that frame
    let mut other = Signer::new(&key(), 9);
    let old = signed_heartbeat(&mut other, NOW_US - 120_000_000);
    // THEN it is stale against the newest accepted timestamp
    assert!(matches!(
        verifier.verify(&old, 0),
        Err(Rejected::Stale { .. })
    ));
}

#[test]
fn unsigned_frames_follow_allow_unsigned() {
    // GIVEN an unsigned MAVLink 2 heartbeat
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(header(), &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    // WHEN signing is required THEN rejected; WHEN allowed THEN accepted
    let mut strict = Verifier::new(&key(), false);
    assert_eq!(strict.verify_raw(&raw, NOW_US), Err(Rejected::Unsigned));
    assert_eq!(strict.counts().unsigned, 1);
    let mut lax = Verifier::new(&key(), true);
    assert_eq!(lax.verify_raw(&raw, NOW_US), Ok(Accepted::Unsigned));
    // AND a MAVLink 1 frame is unsigned by nature
    assert_eq!(
        strict.verify(&[0xFE, 0, 0, 1, 1, 0, 0, 0], NOW_US),
        Err(Rejected::Unsigned)
    );
}

#[test]
fn sign_frame_signs_a_frame_built_by_hand() {
    // GIVEN an unsigned frame as bytes
    let mut raw = MAVLinkV2MessageRaw::new();
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
    raw.serialize_message(header(), &msg);
    let mut signer = Signer::new(&key(), 2);
    // WHEN it is signed as bytes
    let extra = MavMessage::extra_crc(msg.message_id());
    let signed = signer.sign_frame(raw.raw_bytes(), extra, NOW_US).unwrap();
    // THEN it verifies, its CRC is valid with the flag set, and it is 13 bytes longer
    assert_eq!(signed.len(), raw.raw_bytes().len() + 13);
    assert!(raw_of(&signed).has_valid_crc::<MavMessage>());
    let mut verifier = Verifier::new(&key(), false);
    assert!(verifier.verify(&signed, NOW_US).is_ok());
    // AND signing it again is refused
    assert_eq!(
        signer.sign_frame(&signed, extra, NOW_US),
        Err(FrameError::AlreadySigned)
    );
}

#[test]
fn timestamps_increase_even_when_the_clock_steps_back() {
    // GIVEN a signer that signed at NOW
    let mut signer = Signer::new(&key(), 0);
    let _ = signed_heartbeat(&mut signer, NOW_US);
    let t1 = signer.last_timestamp();
    // WHEN the clock goes back an hour and another frame is signed
    let _ = signed_heartbeat(&mut signer, NOW_US - 3_600_000_000);
    // THEN its timestamp is still one tick later
    assert_eq!(signer.last_timestamp(), t1 + 1);
    // AND the timestamp is 10 µs units since 2015-01-01
    assert_eq!(
        signing_timestamp((SIGNING_EPOCH_UNIX_S + 1) * 1_000_000),
        100_000
    );
}

#[test]
fn truncated_and_garbage_frames_are_malformed_not_panics() {
    // GIVEN a good signed frame
    let mut signer = Signer::new(&key(), 0);
    let frame = signed_heartbeat(&mut signer, NOW_US);
    let mut verifier = Verifier::new(&key(), false);
    // WHEN each prefix of it is verified THEN none is accepted and nothing panics
    for n in 0..frame.len() {
        assert!(verifier.verify(&frame[..n], NOW_US).is_err());
    }
    // AND unknown incompatibility flags are malformed
    let mut odd = frame.clone();
    odd[2] |= 0x80;
    assert!(matches!(
        verifier.verify(&odd, NOW_US),
        Err(Rejected::Malformed(FrameError::UnsupportedFlags(_)))
    ));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic_and_are_never_accepted_as_signed(
        mut bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..300),
        now_us in proptest::prelude::any::<u64>(),
        shape_as_signed_v2 in proptest::prelude::any::<bool>(),
    ) {
        // Half the cases look like signed v2 frames with a consistent length, so the
        // checks past the header are reached too.
        if shape_as_signed_v2 && bytes.len() >= 25 {
            bytes[0] = 0xFD;
            bytes[1] = bytes[1].min((bytes.len() - 25) as u8);
            bytes[2] &= 0x01;
        }
        // GIVEN arbitrary bytes and an arbitrary clock WHEN verified THEN no panic, and no
        // forged "signed" acceptance (a 48-bit signature cannot be guessed in 2000 tries)
        let mut verifier = Verifier::new(&key(), true);
        let r = verifier.verify(&bytes, now_us);
        proptest::prop_assert!(!matches!(r, Ok(Accepted::Signed { .. })), "{r:?}");
        // AND signing them as a frame either works or says why, never panics
        let mut signer = Signer::new(&key(), 0);
        let _ = signer.sign_frame(&bytes, 0, now_us);
    }
}

#[test]
fn key_files_raw_hex_and_passphrase() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, data: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, data).unwrap();
        p
    };
    // GIVEN 32 raw bytes THEN they are the key
    let raw: Vec<u8> = (0u8..32).collect();
    let k = SigningKey::from_file(&write("raw", &raw)).unwrap();
    assert_eq!(k.as_bytes()[..], raw[..]);
    assert_eq!(k.source(), KeySource::Raw);
    // GIVEN the same in hex with spaces and a newline THEN the same key
    let hex: String = raw.iter().map(|b| format!("{b:02X} ")).collect();
    let k2 = SigningKey::from_file(&write("hex", format!("{hex}\n").as_bytes())).unwrap();
    assert_eq!(k2.as_bytes(), k.as_bytes());
    assert_eq!(k2.source(), KeySource::Hex);
    // GIVEN a passphrase with a newline THEN SHA-256 of the passphrase without it
    let k3 = SigningKey::from_file(&write("pass", b"hello\n")).unwrap();
    assert_eq!(k3, SigningKey::from_passphrase("hello"));
    // SHA-256("hello"), as `python3 -c 'import hashlib;print(hashlib.sha256(b"hello").hexdigest())'`
    assert_eq!(
        k3.as_bytes()[..4],
        [0x2c, 0xf2, 0x4d, 0xba],
        "MAVProxy derives the key as sha256(passphrase)"
    );
    // AND Debug never shows the bytes
    let shown = format!("{k3:?}");
    assert!(
        shown.contains("redacted") && !shown.contains("44, 242"),
        "{shown}"
    );
    // AND neither does the Debug of a signer or verifier holding it
    for shown in [
        format!("{:?}", Signer::new(&k3, 0)),
        format!("{:?}", Verifier::new(&k3, false)),
    ] {
        assert!(
            !shown.contains("44, 242") && shown.contains("redacted"),
            "{shown}"
        );
    }
}

#[test]
fn key_file_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    // GIVEN an empty file and a newline-only file THEN "empty", naming the file
    for (name, data) in [("empty.key", &b""[..]), ("nl.key", &b"\n"[..])] {
        let p = dir.path().join(name);
        std::fs::write(&p, data).unwrap();
        let e = SigningKey::from_file(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains("empty"), "{e}");
    }
    // GIVEN a missing file THEN "cannot read", naming it
    let p = dir.path().join("missing.key");
    let e = SigningKey::from_file(&p).unwrap_err().to_string();
    assert!(
        e.contains("missing.key") && e.contains("cannot read"),
        "{e}"
    );
    // GIVEN a big file THEN too large
    let p = dir.path().join("big.key");
    std::fs::write(&p, vec![b'a'; 10_000]).unwrap();
    assert!(matches!(
        SigningKey::from_file(&p),
        Err(SigningError::TooLarge { .. })
    ));
}
