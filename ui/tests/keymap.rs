//! One keymap: the TUI's help and footer, the GUI's shortcuts and the prompts of `pourlab
//! run` all name the keys of `front::ACTION_KEYS`, and a key means the same action in each.

use pourlab::session::fault::FaultKind;
use pourlab::session::protocol::{Action, PromptKind};
use pourlab_ui::front::{ACTION_KEYS, action_of_key, key_of};

#[test]
fn every_action_has_one_key_and_every_key_one_action() {
    for (i, (k, a, _)) in ACTION_KEYS.iter().enumerate() {
        assert_eq!(key_of(*a), Some(*k));
        assert_eq!(action_of_key(*k, None), Some(*a));
        assert!(ACTION_KEYS[i + 1..].iter().all(|(k2, a2, _)| k2 != k && a2 != a), "{k} / {a:?} twice");
    }
    // `s` is no action anywhere (the TUI's `s` saves; skipping is `k` everywhere)
    assert_eq!(action_of_key('s', None), None);
    assert_eq!(key_of(Action::SkipTrial), Some('k'));
    // after a failed save, y and c answer the save
    let save = PromptKind::Fault { kind: FaultKind::SaveFailed, message: String::new(), trial: None };
    assert_eq!(action_of_key('y', Some(&save)), Some(Action::RetrySave));
    assert_eq!(action_of_key('c', Some(&save)), Some(Action::ContinueUnsaved));
    assert_eq!(action_of_key('y', None), Some(Action::RetryTrial));
}

#[test]
fn the_tui_help_lists_the_shared_keys() {
    for (key, _, action) in pourlab_ui::tui::KEYS.iter() {
        if let Some(a) = action
            && key.chars().count() == 1
        {
            // a shared key shows the shared action (`n`, step one trial, is the TUI's own
            // and shown when resuming is allowed)
            let c = key.chars().next().unwrap_or(' ');
            if let Some(shared) = action_of_key(c, None) {
                assert_eq!(shared, *a, "the TUI's help says `{key}` is {a:?}");
            }
        }
    }
    for (k, a, _) in ACTION_KEYS {
        assert!(
            pourlab_ui::tui::KEYS.iter().any(|(key, _, action)| *key == k.to_string() && *action == Some(a)),
            "the TUI's help has no line for `{k}` ({a:?})"
        );
    }
}

#[test]
fn the_gui_overlay_lists_the_shared_keys() {
    let shown = pourlab_ui::gui::shortcuts();
    for (k, _, what) in ACTION_KEYS.iter().filter(|(k, _, _)| *k != 'm') {
        assert!(shown.iter().any(|(key, w)| *key == k.to_ascii_uppercase().to_string() && w == what), "`{k}` missing");
    }
}
