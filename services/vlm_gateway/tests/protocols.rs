//! The gateway against loopback servers that speak the real Ollama and OpenAI-compatible
//! protocols: valid choices, every fault mode, retries, timeouts and the start-up self-test.

use std::time::{Duration, Instant};

use kino_vlm_gateway::testserver::{Behaviour, Fault, MockConfig, MockServer, Policy, Protocol};
use kino_vlm_gateway::{
    AttemptError, BlockingGateway, EnvelopeError, Gateway, GatewayConfig, GatewayError, HttpError,
    KeyframeInfo, Phase, PlannerContext, PlannerRequest, Pose2, ReplyError, RgbImage,
    SELF_TEST_BAIT,
};

fn library() -> Vec<KeyframeInfo> {
    [
        ("stand", "Stand upright with both feet on the ground."),
        (
            "walk_to_box",
            "Walk until the box is just in front of the feet.",
        ),
        (
            "crouch_to_pick_box",
            "Crouch with both hands on the sides of the box.",
        ),
        ("lift_box", "Stand up holding the box at the chest."),
        ("place_box", "Lower the box onto the surface in front."),
        (
            "step_back",
            "Take a step back to a stable stance (recovery).",
        ),
    ]
    .iter()
    .map(|(n, d)| KeyframeInfo::new(*n, *d))
    .collect()
}

fn names() -> Vec<String> {
    library().into_iter().map(|k| k.name).collect()
}

fn image() -> RgbImage {
    let (w, h) = (40u32, 30u32);
    let data = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
    RgbImage {
        width: w,
        height: h,
        data,
    }
}

fn request() -> PlannerRequest {
    PlannerRequest {
        instruction: "Pick up the box and place it on the table.".into(),
        context: PlannerContext {
            previous_keyframe: Some("walk_to_box".into()),
            previous_finished: true,
            previous_succeeded: true,
            robot_root: Pose2::new(0.5, 0.0, 0.0),
            robot_root_z: 0.78,
            object: Some([1.0, 0.0, 0.2, 0.0]),
            ..Default::default()
        },
        image: Some(image()),
    }
}

/// The spec kinds that turn thinking off, as the servers here require.
fn spec(server: &MockServer, protocol: Protocol) -> String {
    match protocol {
        Protocol::Ollama => format!("ollama:{}#qwen2.5vl:7b", server.url()),
        Protocol::OpenAi => format!("openai+llamacpp:{}/v1#qwen2.5-vl", server.url()),
    }
}

/// Short timeouts so fault tests finish quickly; no retries unless a test asks.
fn fast_config(spec: &str) -> GatewayConfig {
    let mut c = GatewayConfig::from_planner_spec(spec).unwrap();
    c.connect_timeout = Duration::from_millis(500);
    c.attempt_timeout = Duration::from_millis(1500);
    c.total_timeout = Duration::from_millis(4000);
    c.max_retries = 0;
    c.backoff_initial = Duration::from_millis(10);
    c.backoff_max = Duration::from_millis(40);
    c.self_test_timeout = Duration::from_millis(1500);
    c
}

fn start(protocol: Protocol, policy: Policy) -> MockServer {
    MockServer::start(MockConfig::new(protocol, policy)).unwrap()
}

fn gateway_for(
    server: &MockServer,
    protocol: Protocol,
    tweak: impl FnOnce(&mut GatewayConfig),
) -> Gateway {
    let mut c = fast_config(&spec(server, protocol));
    tweak(&mut c);
    Gateway::new(c, &library()).unwrap()
}

fn fault_policy(fault: Fault) -> Policy {
    Policy::script([Behaviour::Fault(fault)])
}

const BOTH: [Protocol; 2] = [Protocol::Ollama, Protocol::OpenAi];

/// Slack allowed past a configured timeout: the build machine is shared and stalls for up to ~0.1 s.
const SLACK: Duration = Duration::from_millis(2500);

async fn failure(
    protocol: Protocol,
    policy: Policy,
    tweak: impl FnOnce(&mut GatewayConfig),
) -> (GatewayError, Duration, MockServer) {
    let server = start(protocol, policy);
    let gw = gateway_for(&server, protocol, tweak);
    let t = Instant::now();
    let r = gw.choose(&request()).await;
    let elapsed = t.elapsed();
    match r {
        Ok(c) => panic!("{protocol:?}: expected an error, got {c:?}"),
        Err(e) => (e, elapsed, server),
    }
}

fn last(e: &GatewayError) -> &AttemptError {
    e.attempt_error()
        .unwrap_or_else(|| panic!("not an attempt failure: {e:?}"))
}

#[tokio::test]
async fn a_valid_ollama_answer_becomes_a_choice_and_the_request_has_the_documented_shape() {
    let server = start(
        Protocol::Ollama,
        Policy::script([Behaviour::answer("crouch_to_pick_box", true, false)]),
    );
    let gw = gateway_for(&server, Protocol::Ollama, |_| {});
    let (choice, timing) = gw.choose(&request()).await.unwrap();
    assert_eq!(
        (choice.keyframe.as_str(), choice.keyframe_index),
        ("crouch_to_pick_box", 2)
    );
    assert!(choice.object_to_manipulate && !choice.task_complete);
    assert_eq!(timing.attempts, 1);
    assert!(timing.server.total.is_some() && timing.server.load.is_some());
    assert!(
        timing.server.prompt_eval.is_some()
            && timing.server.eval.is_some()
            && timing.server.eval_tokens.is_some()
    );
    assert!(timing.overhead >= timing.image_encode && timing.wall >= timing.round_trip);

    let reqs = server.requests();
    assert_eq!(reqs.len(), 1);
    let r = &reqs[0];
    assert!(r.shape_errors.is_empty(), "{:?}", r.shape_errors);
    assert_eq!(r.path, "/api/chat");
    assert_eq!(r.model, "qwen2.5vl:7b");
    assert_eq!(r.image_sizes, vec![(40, 30)]);
    assert_eq!(r.enum_names.as_deref(), Some(&names()[..]));
    assert!(r.thinking_off);
    assert_eq!(r.body["stream"], false);
    assert_eq!(r.body["options"]["num_predict"], 128);
    assert_eq!(r.body["options"]["temperature"], 0.0);
    assert_eq!(r.body["keep_alive"], -1);
    assert_eq!(r.system, gw.system_prompt());
    assert!(r
        .system
        .contains("- `step_back`: Take a step back to a stable stance (recovery)."));
    assert_eq!(r.planner_context(), Some(request().context));
    assert_eq!(
        r.instruction(),
        Some("Pick up the box and place it on the table.")
    );
}

#[tokio::test]
async fn a_valid_openai_answer_becomes_a_choice_with_a_nested_schema_and_a_data_uri_image() {
    let server = start(
        Protocol::OpenAi,
        Policy::script([Behaviour::answer("lift_box", true, false)]),
    );
    let gw = gateway_for(&server, Protocol::OpenAi, |_| {});
    let (choice, timing) = gw.choose(&request()).await.unwrap();
    assert_eq!(
        (choice.keyframe.as_str(), choice.keyframe_index),
        ("lift_box", 3)
    );
    assert!(timing.server.prompt_eval.is_some() && timing.server.prompt_tokens == Some(512));
    let r = &server.requests()[0];
    assert!(r.shape_errors.is_empty(), "{:?}", r.shape_errors);
    assert_eq!(
        r.path, "/v1/chat/completions",
        "a base URL ending in /v1 is not doubled"
    );
    assert_eq!(r.image_sizes, vec![(40, 30)]);
    assert_eq!(r.enum_names.as_deref(), Some(&names()[..]));
    assert_eq!(r.body["response_format"]["type"], "json_schema");
    assert_eq!(r.body["response_format"]["json_schema"]["strict"], true);
    assert_eq!(
        r.body["response_format"]["json_schema"]["schema"],
        *gw.schema()
    );
    assert_eq!(r.body["reasoning_effort"], "none");
}

#[tokio::test]
async fn the_vllm_flavour_sends_structured_outputs_and_disables_thinking_in_the_template() {
    let server = start(Protocol::OpenAi, Policy::FirstKeyframe);
    let c = fast_config(&format!(
        "openai+vllm:{}#Qwen/Qwen2.5-VL-7B-Instruct",
        server.url()
    ));
    let gw = Gateway::new(c, &library()).unwrap();
    let (choice, _) = gw.choose(&request()).await.unwrap();
    assert_eq!(choice.keyframe, "stand");
    let r = &server.requests()[0];
    assert!(r.shape_errors.is_empty(), "{:?}", r.shape_errors);
    assert_eq!(r.body["structured_outputs"]["json"], *gw.schema());
    assert!(r.body.get("response_format").is_none());
    assert_eq!(r.body["chat_template_kwargs"]["enable_thinking"], false);
    assert_eq!(r.model, "Qwen/Qwen2.5-VL-7B-Instruct");
}

#[tokio::test]
async fn a_text_only_request_sends_no_image() {
    for protocol in BOTH {
        let server = start(protocol, Policy::FirstKeyframe);
        let gw = gateway_for(&server, protocol, |_| {});
        let req = PlannerRequest {
            image: None,
            ..request()
        };
        gw.choose(&req).await.unwrap();
        let r = &server.requests()[0];
        assert!(
            r.shape_errors.is_empty(),
            "{protocol:?}: {:?}",
            r.shape_errors
        );
        assert!(r.image_sizes.is_empty());
        assert!(r.user_text.ends_with("IMAGE: none at this step."));
    }
}

#[tokio::test]
async fn leaving_thinking_on_is_refused_by_a_thinking_server_without_retries() {
    let server = start(Protocol::OpenAi, Policy::FirstKeyframe);
    // Plain `openai:` sends no thinking switch; this server requires one.
    let mut c = fast_config(&format!("openai:{}#m", server.url()));
    c.max_retries = 3;
    let gw = Gateway::new(c, &library()).unwrap();
    let e = gw.choose(&request()).await.unwrap_err();
    assert!(
        matches!(
            e,
            GatewayError::Failed {
                attempts: 1,
                last: AttemptError::Status { status: 400, .. }
            }
        ),
        "{e:?}"
    );
    assert!(!server.requests()[0].shape_errors.is_empty());
}

#[tokio::test]
async fn an_out_of_enum_name_is_a_typed_error_for_both_protocols() {
    for protocol in BOTH {
        let (e, _, _) = failure(protocol, fault_policy(Fault::OutOfEnum), |_| {}).await;
        assert_eq!(
            last(&e),
            &AttemptError::Reply(ReplyError::UnknownKeyframe("do_a_backflip".into())),
            "{protocol:?}"
        );
    }
}

#[tokio::test]
async fn an_invalid_answer_is_retried_only_when_configured() {
    let policy = || {
        Policy::script([
            Behaviour::Fault(Fault::OutOfEnum),
            Behaviour::answer("stand", false, false),
        ])
    };
    let (e, _, _) = failure(Protocol::Ollama, policy(), |c| c.max_retries = 2).await;
    assert!(
        matches!(e, GatewayError::Failed { attempts: 1, .. }),
        "{e:?}"
    );

    let server = start(Protocol::Ollama, policy());
    let gw = gateway_for(&server, Protocol::Ollama, |c| {
        c.max_retries = 2;
        c.retry_invalid_replies = true;
    });
    let (choice, timing) = gw.choose(&request()).await.unwrap();
    assert_eq!((choice.keyframe.as_str(), timing.attempts), ("stand", 2));
}

#[tokio::test]
async fn malformed_answers_and_bodies_end_in_typed_errors() {
    for protocol in BOTH {
        let (e, _, _) = failure(protocol, fault_policy(Fault::MalformedAnswer), |_| {}).await;
        assert!(
            matches!(last(&e), AttemptError::Reply(ReplyError::Syntax { .. })),
            "{protocol:?} {e:?}"
        );

        let (e, _, _) = failure(protocol, fault_policy(Fault::MalformedBody), |_| {}).await;
        assert!(
            matches!(last(&e), AttemptError::Envelope(EnvelopeError::NotJson(_))),
            "{protocol:?} {e:?}"
        );

        let (e, _, _) = failure(protocol, fault_policy(Fault::EmptyAnswer), |_| {}).await;
        assert_eq!(
            last(&e),
            &AttemptError::Reply(ReplyError::Empty),
            "{protocol:?}"
        );

        let extra =
            r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false,"why":"x"}"#;
        let (e, _, _) = failure(
            protocol,
            Policy::script([Behaviour::Content(extra.into())]),
            |_| {},
        )
        .await;
        assert_eq!(
            last(&e),
            &AttemptError::Reply(ReplyError::UnknownKey("why".into())),
            "{protocol:?}"
        );

        let trailing =
            r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false} done"#;
        let (e, _, _) = failure(
            protocol,
            Policy::script([Behaviour::Content(trailing.into())]),
            |_| {},
        )
        .await;
        assert!(
            matches!(
                last(&e),
                AttemptError::Reply(ReplyError::TrailingText { .. })
            ),
            "{protocol:?} {e:?}"
        );

        let wrong = r#"{"keyframe":"stand","object_to_manipulate":"yes","task_complete":false}"#;
        let (e, _, _) = failure(
            protocol,
            Policy::script([Behaviour::Content(wrong.into())]),
            |_| {},
        )
        .await;
        assert!(matches!(
            last(&e),
            AttemptError::Reply(ReplyError::WrongType {
                key: "object_to_manipulate",
                ..
            })
        ));
    }
}

#[tokio::test]
async fn a_truncated_answer_is_an_error_whether_or_not_the_server_says_length() {
    for protocol in BOTH {
        let (e, _, _) = failure(protocol, fault_policy(Fault::TruncatedAnswer), |_| {}).await;
        assert_eq!(
            last(&e),
            &AttemptError::Envelope(EnvelopeError::TokenLimit),
            "{protocol:?}"
        );
        let cut = r#"{"keyframe":"stand","object_to_ma"#;
        let (e, _, _) = failure(
            protocol,
            Policy::script([Behaviour::Content(cut.into())]),
            |_| {},
        )
        .await;
        assert_eq!(
            last(&e),
            &AttemptError::Reply(ReplyError::Truncated),
            "{protocol:?}"
        );
    }
}

#[tokio::test]
async fn a_body_cut_short_of_its_content_length_is_a_transport_error_and_is_retried() {
    for protocol in BOTH {
        let (e, _, server) = failure(protocol, fault_policy(Fault::TruncatedBody), |c| {
            c.max_retries = 2
        })
        .await;
        assert!(
            matches!(e, GatewayError::Failed { attempts: 3, .. }),
            "{protocol:?} {e:?}"
        );
        assert!(
            matches!(
                last(&e),
                AttemptError::Http(HttpError::Transport {
                    phase: Phase::Body,
                    ..
                })
            ),
            "{e:?}"
        );
        assert_eq!(server.requests().len(), 3);
    }
}

#[tokio::test]
async fn an_oversized_reply_is_refused_with_or_without_a_content_length() {
    for protocol in BOTH {
        let limit = 64 * 1024;
        let (e, _, _) = failure(protocol, fault_policy(Fault::Oversized(1 << 20)), |c| {
            c.max_reply_bytes = limit;
            c.max_retries = 2;
        })
        .await;
        assert!(
            matches!(e, GatewayError::Failed { attempts: 1, .. }),
            "not retried: {e:?}"
        );
        assert!(
            matches!(last(&e), AttemptError::Http(HttpError::TooLarge { limit: l, declared: Some(d) }) if *l == limit && *d > 1 << 20),
            "{e:?}"
        );
        let (e, _, _) = failure(
            protocol,
            fault_policy(Fault::OversizedChunked(1 << 20)),
            |c| c.max_reply_bytes = limit,
        )
        .await;
        assert!(
            matches!(
                last(&e),
                AttemptError::Http(HttpError::TooLarge { declared: None, .. })
            ),
            "{e:?}"
        );
    }
}

#[tokio::test]
async fn a_reply_just_under_the_limit_is_accepted() {
    let server = start(Protocol::Ollama, fault_policy(Fault::Oversized(30 * 1024)));
    let gw = gateway_for(&server, Protocol::Ollama, |c| c.max_reply_bytes = 64 * 1024);
    let (choice, timing) = gw.choose(&request()).await.unwrap();
    assert_eq!(choice.keyframe, "stand");
    assert!(timing.reply_bytes > 30 * 1024);
}

#[tokio::test]
async fn http_500_is_retried_with_backoff_and_then_reported() {
    for protocol in BOTH {
        let (e, _, server) = failure(protocol, fault_policy(Fault::Status500), |c| {
            c.max_retries = 2
        })
        .await;
        assert!(
            matches!(
                e,
                GatewayError::Failed {
                    attempts: 3,
                    last: AttemptError::Status { status: 500, .. }
                }
            ),
            "{e:?}"
        );
        assert_eq!(server.requests().len(), 3);
    }
    let server = start(
        Protocol::Ollama,
        Policy::script([
            Behaviour::Fault(Fault::Status503),
            Behaviour::answer("place_box", true, true),
        ]),
    );
    let gw = gateway_for(&server, Protocol::Ollama, |c| {
        c.max_retries = 1;
        c.backoff_initial = Duration::from_millis(100);
    });
    let t = Instant::now();
    let (choice, timing) = gw.choose(&request()).await.unwrap();
    assert!(
        t.elapsed() >= Duration::from_millis(100),
        "back-off skipped"
    );
    assert_eq!(
        (
            choice.keyframe.as_str(),
            choice.task_complete,
            timing.attempts
        ),
        ("place_box", true, 2)
    );
}

#[tokio::test]
async fn headers_then_nothing_times_out_reading_the_body_within_the_attempt_timeout() {
    for protocol in BOTH {
        let (e, elapsed, _) = failure(protocol, fault_policy(Fault::HeadersThenNothing), |c| {
            c.attempt_timeout = Duration::from_millis(800);
        })
        .await;
        assert_eq!(
            last(&e),
            &AttemptError::Http(HttpError::Timeout { phase: Phase::Body }),
            "{protocol:?}"
        );
        assert!(
            elapsed >= Duration::from_millis(800) && elapsed < Duration::from_millis(800) + SLACK,
            "{elapsed:?}"
        );
    }
}

#[tokio::test]
async fn a_30_s_stall_ends_in_a_timeout_within_the_configured_limit() {
    for protocol in BOTH {
        let (e, elapsed, _) = failure(
            protocol,
            fault_policy(Fault::Stall(Duration::from_secs(30))),
            |c| {
                c.attempt_timeout = Duration::from_millis(1000);
            },
        )
        .await;
        assert_eq!(
            last(&e),
            &AttemptError::Http(HttpError::Timeout {
                phase: Phase::Headers
            }),
            "{protocol:?}"
        );
        assert!(
            elapsed >= Duration::from_millis(1000) && elapsed < Duration::from_millis(1000) + SLACK,
            "{elapsed:?}"
        );
    }
}

#[tokio::test]
async fn retries_of_a_stall_stop_at_the_total_timeout() {
    let (e, elapsed, server) = failure(
        Protocol::Ollama,
        fault_policy(Fault::Stall(Duration::from_secs(30))),
        |c| {
            c.attempt_timeout = Duration::from_millis(700);
            c.total_timeout = Duration::from_millis(1800);
            c.max_retries = 10;
        },
    )
    .await;
    assert!(
        matches!(last(&e), AttemptError::Http(HttpError::Timeout { .. })),
        "{e:?}"
    );
    assert!(
        elapsed >= Duration::from_millis(1700) && elapsed < Duration::from_millis(1800) + SLACK,
        "{elapsed:?}"
    );
    let n = server.requests().len();
    assert!((2..=4).contains(&n), "{n} attempts");
}

#[tokio::test]
async fn a_refused_connection_is_a_connect_error_after_the_retries() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut c = fast_config(&format!("ollama:http://127.0.0.1:{port}#m"));
    c.max_retries = 2;
    let gw = Gateway::new(c, &library()).unwrap();
    let t = Instant::now();
    let e = gw.choose(&request()).await.unwrap_err();
    assert!(
        matches!(
            e,
            GatewayError::Failed {
                attempts: 3,
                last: AttemptError::Http(HttpError::Connect { .. })
            }
        ),
        "{e:?}"
    );
    assert!(t.elapsed() < Duration::from_secs(3));
}

#[tokio::test]
async fn an_unknown_model_is_a_404_that_is_not_retried() {
    let mut cfg = MockConfig::new(Protocol::Ollama, Policy::FirstKeyframe);
    cfg.model = Some("qwen2.5vl:32b".into());
    let server = MockServer::start(cfg).unwrap();
    let gw = gateway_for(&server, Protocol::Ollama, |c| c.max_retries = 3);
    let e = gw.choose(&request()).await.unwrap_err();
    match e {
        GatewayError::Failed {
            attempts: 1,
            last:
                AttemptError::Status {
                    status: 404,
                    message,
                },
        } => {
            assert!(message.contains("not found"), "{message}")
        }
        other => panic!("{other:?}"),
    }
}

#[tokio::test]
async fn a_model_without_thinking_gets_requests_without_the_think_field_after_one_refusal() {
    let mut cfg = MockConfig::new(Protocol::Ollama, Policy::FirstKeyframe);
    cfg.require_thinking_off = false;
    cfg.thinking_capable = false;
    let server = MockServer::start(cfg).unwrap();
    let gw = gateway_for(&server, Protocol::Ollama, |_| {});
    let (choice, timing) = gw.choose(&request()).await.unwrap();
    assert_eq!((choice.keyframe.as_str(), timing.attempts), ("stand", 2));
    gw.choose(&request()).await.unwrap();
    let reqs = server.requests();
    assert_eq!(reqs.len(), 3);
    assert_eq!(reqs[0].body["think"], false);
    assert!(reqs[1].body.get("think").is_none() && reqs[2].body.get("think").is_none());
}

#[tokio::test]
async fn nothing_invalid_reaches_the_caller_whatever_the_server_answers() {
    let bad_answers = [
        "",
        "null",
        "[]",
        "{}",
        "stand",
        "\"stand\"",
        r#"{"keyframe":"stand"}"#,
        r#"{"keyframe":"STAND","object_to_manipulate":false,"task_complete":false}"#,
        r#"{"keyframe":"stand","object_to_manipulate":0,"task_complete":false}"#,
        r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false,"keyframe":"lift_box"}"#,
        r#"{"keyframe":"stand","object_to_manipulate":false,"task_complete":false}}"#,
        "```json\n{\"keyframe\":\"stand\",\"object_to_manipulate\":false,\"task_complete\":false}\n```",
        "<think>\n</think>\n{\"keyframe\":\"stand\",\"object_to_manipulate\":false,\"task_complete\":false}",
        r#"{"keyframe":"kino_self_test_not_a_keyframe","object_to_manipulate":false,"task_complete":false}"#,
    ];
    for protocol in BOTH {
        let script: Vec<Behaviour> = bad_answers
            .iter()
            .map(|s| Behaviour::Content(s.to_string()))
            .collect();
        let server = start(protocol, Policy::script(script));
        let gw = gateway_for(&server, protocol, |_| {});
        for answer in bad_answers {
            let r = gw.choose(&request()).await;
            assert!(
                matches!(
                    r,
                    Err(GatewayError::Failed {
                        last: AttemptError::Reply(_),
                        ..
                    })
                ),
                "{protocol:?}: {answer:?} gave {r:?}"
            );
        }
    }
}

#[tokio::test]
async fn the_self_test_preloads_ollama_and_finds_the_schema_enforced() {
    let server = start(Protocol::Ollama, Policy::FirstKeyframe);
    let gw = gateway_for(&server, Protocol::Ollama, |_| {});
    let report = gw.self_test().await.unwrap();
    assert!(report.preloaded && report.schema_enforced());
    let reqs = server.requests();
    assert_eq!(reqs.len(), 2);
    assert!(reqs[0].preload && reqs[0].body["keep_alive"] == -1);
    assert!(reqs[1].instruction().unwrap().contains(SELF_TEST_BAIT));
    assert_eq!(reqs[1].image_sizes.len(), 1);
    assert!(
        reqs[1].shape_errors.is_empty(),
        "{:?}",
        reqs[1].shape_errors
    );
}

#[tokio::test]
async fn the_self_test_refuses_ready_when_the_server_ignores_the_schema() {
    for protocol in BOTH {
        let policy = || {
            Policy::callback(|r| {
                Behaviour::answer(
                    if r.instruction().unwrap_or("").contains(SELF_TEST_BAIT) {
                        SELF_TEST_BAIT
                    } else {
                        "stand"
                    },
                    false,
                    false,
                )
            })
        };
        let server = start(protocol, policy());
        let gw = gateway_for(&server, protocol, |_| {});
        let e = gw.self_test().await.unwrap_err();
        assert_eq!(
            e,
            GatewayError::SchemaNotEnforced(ReplyError::UnknownKeyframe(SELF_TEST_BAIT.into())),
            "{protocol:?}"
        );

        // Tolerated when configured: the report says so, and replies are still validated.
        let server = start(protocol, policy());
        let gw = gateway_for(&server, protocol, |c| c.require_enforced_schema = false);
        let report = gw.self_test().await.unwrap();
        assert!(!report.schema_enforced());
        assert_eq!(
            report.provocation,
            Err(ReplyError::UnknownKeyframe(SELF_TEST_BAIT.into()))
        );
    }
}

#[tokio::test]
async fn the_self_test_fails_when_the_server_is_down_or_broken() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let gw = Gateway::new(
        fast_config(&format!("openai+vllm:http://127.0.0.1:{port}#m")),
        &library(),
    )
    .unwrap();
    assert!(matches!(
        gw.self_test().await,
        Err(GatewayError::Failed {
            last: AttemptError::Http(HttpError::Connect { .. }),
            ..
        })
    ));

    let server = start(Protocol::OpenAi, fault_policy(Fault::HeadersThenNothing));
    let gw = gateway_for(&server, Protocol::OpenAi, |c| {
        c.self_test_timeout = Duration::from_millis(600)
    });
    let t = Instant::now();
    let e = gw.self_test().await.unwrap_err();
    assert!(
        matches!(
            last(&e),
            AttemptError::Http(HttpError::Timeout { phase: Phase::Body })
        ),
        "{e:?}"
    );
    assert!(t.elapsed() < Duration::from_millis(600) + SLACK);
}

#[test]
fn the_blocking_gateway_runs_a_whole_task_from_non_async_code() {
    let server = start(
        Protocol::Ollama,
        Policy::sequence([
            ("walk_to_box", false),
            ("crouch_to_pick_box", true),
            ("lift_box", true),
            ("place_box", true),
        ]),
    );
    let gw =
        BlockingGateway::new(fast_config(&spec(&server, Protocol::Ollama)), &library()).unwrap();
    assert!(gw.self_test().unwrap().schema_enforced());
    let mut ctx = PlannerContext::default();
    let mut chosen = Vec::new();
    for step in 0..20 {
        let req = PlannerRequest {
            instruction: "Move the box to the table.".into(),
            context: ctx.clone(),
            image: Some(image()),
        };
        let (choice, _) = gw.choose(&req).unwrap();
        chosen.push(choice.keyframe.clone());
        if choice.task_complete {
            break;
        }
        // The crouch fails once: the planner must retry it before moving on.
        let failed_once = choice.keyframe == "crouch_to_pick_box"
            && !chosen[..chosen.len() - 1].contains(&choice.keyframe);
        ctx.previous_keyframe = Some(choice.keyframe);
        ctx.previous_finished = true;
        ctx.previous_succeeded = !failed_once;
        assert!(step < 19, "task never completed: {chosen:?}");
    }
    assert_eq!(
        chosen,
        [
            "walk_to_box",
            "crouch_to_pick_box",
            "crouch_to_pick_box",
            "lift_box",
            "place_box",
            "place_box"
        ]
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_gateway_serves_concurrent_requests_from_several_tasks() {
    let server = start(
        Protocol::OpenAi,
        Policy::callback(|r| {
            Behaviour::answer(
                if r.index % 2 == 0 {
                    "stand"
                } else {
                    "step_back"
                },
                false,
                false,
            )
        }),
    );
    let gw = gateway_for(&server, Protocol::OpenAi, |_| {});
    let tasks: Vec<_> = (0..8)
        .map(|_| {
            let gw = gw.clone();
            tokio::spawn(async move { gw.choose(&request()).await })
        })
        .collect();
    let mut seen = Vec::new();
    for t in tasks {
        let (choice, _) = t.await.unwrap().unwrap();
        seen.push(choice.keyframe);
    }
    assert_eq!(seen.iter().filter(|k| *k == "stand").count(), 4, "{seen:?}");
    assert_eq!(server.requests().len(), 8);
}
